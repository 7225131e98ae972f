//! HTML escaping of every string that comes from data (session ids,
//! measurement names, warnings, check messages, file paths).

/// `text` with `&`, `<`, `>`, `"` and `'` replaced by character
/// references, safe inside element content and quoted attribute values.
pub fn escape_html(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            _ => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markup_characters_become_references_and_the_rest_is_kept() {
        assert_eq!(
            escape_html(r#"<script>alert("x & 'y'")</script>"#),
            "&lt;script&gt;alert(&quot;x &amp; &#39;y&#39;&quot;)&lt;/script&gt;"
        );
        assert_eq!(
            escape_html("Taillenumfang 80 % — ok"),
            "Taillenumfang 80 % — ok"
        );
        // Escaping twice escapes the ampersands of the first pass.
        assert_eq!(escape_html("&lt;"), "&amp;lt;");
    }
}
