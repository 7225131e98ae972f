//! A tiny 5×7 bitmap font of our own for the preview's labels, so the image
//! needs no system font: digits, the capitals A-Z, a lowercase `m` (for
//! "mm"), and `. , - + : / % < > ( ) = _ #` and space. Other lowercase
//! letters are drawn as their capitals; any other character as a hollow box.
//!
//! Glyph data: seven rows of five cells each, `#` = ink, drawn for this
//! project (not taken from any font). Text is drawn with an integer scale;
//! each character advances `(GLYPH_WIDTH + 1) · scale` pixels.

use image::{Rgb, RgbImage};

/// Glyph width in cells.
pub const GLYPH_WIDTH: u32 = 5;
/// Glyph height in cells.
pub const GLYPH_HEIGHT: u32 = 7;

type Glyph = [&'static str; 7];

#[rustfmt::skip]
const BOX: Glyph = ["#####", "#   #", "#   #", "#   #", "#   #", "#   #", "#####"];

/// The rows of `c`'s glyph (`#` = ink), or `None` for a character the font
/// lacks (drawn as a hollow box by [`draw_text`]).
#[rustfmt::skip]
pub fn glyph(c: char) -> Option<Glyph> {
    let c = if c.is_ascii_lowercase() && c != 'm' {
        c.to_ascii_uppercase()
    } else {
        c
    };
    let g: Glyph = match c {
        '0' => [" ### ", "#   #", "#   #", "# # #", "#   #", "#   #", " ### "],
        '1' => ["  #  ", " ##  ", "# #  ", "  #  ", "  #  ", "  #  ", "#####"],
        '2' => [" ### ", "#   #", "    #", "   # ", "  #  ", " #   ", "#####"],
        '3' => ["#### ", "    #", "    #", " ### ", "    #", "    #", "#### "],
        '4' => ["   # ", "  ## ", " # # ", "#  # ", "#####", "   # ", "   # "],
        '5' => ["#####", "#    ", "#### ", "    #", "    #", "#   #", " ### "],
        '6' => ["  ## ", " #   ", "#    ", "#### ", "#   #", "#   #", " ### "],
        '7' => ["#####", "    #", "   # ", "  #  ", "  #  ", " #   ", " #   "],
        '8' => [" ### ", "#   #", "#   #", " ### ", "#   #", "#   #", " ### "],
        '9' => [" ### ", "#   #", "#   #", " ####", "    #", "   # ", " ##  "],
        'A' => ["  #  ", " # # ", "#   #", "#   #", "#####", "#   #", "#   #"],
        'B' => ["#### ", "#   #", "#   #", "#### ", "#   #", "#   #", "#### "],
        'C' => [" ####", "#    ", "#    ", "#    ", "#    ", "#    ", " ####"],
        'D' => ["###  ", "#  # ", "#   #", "#   #", "#   #", "#  # ", "###  "],
        'E' => ["#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#####"],
        'F' => ["#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#    "],
        'G' => [" ####", "#    ", "#    ", "#  ##", "#   #", "#   #", " ####"],
        'H' => ["#   #", "#   #", "#   #", "#####", "#   #", "#   #", "#   #"],
        'I' => [" ### ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", " ### "],
        'J' => ["  ###", "    #", "    #", "    #", "    #", "#   #", " ### "],
        'K' => ["#   #", "#  # ", "# #  ", "##   ", "# #  ", "#  # ", "#   #"],
        'L' => ["#    ", "#    ", "#    ", "#    ", "#    ", "#    ", "#####"],
        'M' => ["#   #", "## ##", "# # #", "# # #", "#   #", "#   #", "#   #"],
        'N' => ["#   #", "##  #", "# # #", "#  ##", "#   #", "#   #", "#   #"],
        'O' => [" ### ", "#   #", "#   #", "#   #", "#   #", "#   #", " ### "],
        'P' => ["#### ", "#   #", "#   #", "#### ", "#    ", "#    ", "#    "],
        'Q' => [" ### ", "#   #", "#   #", "#   #", "# # #", "#  # ", " ## #"],
        'R' => ["#### ", "#   #", "#   #", "#### ", "# #  ", "#  # ", "#   #"],
        'S' => [" ####", "#    ", "#    ", " ### ", "    #", "    #", "#### "],
        'T' => ["#####", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  "],
        'U' => ["#   #", "#   #", "#   #", "#   #", "#   #", "#   #", " ### "],
        'V' => ["#   #", "#   #", "#   #", "#   #", " # # ", " # # ", "  #  "],
        'W' => ["#   #", "#   #", "#   #", "# # #", "# # #", "## ##", "#   #"],
        'X' => ["#   #", " # # ", "  #  ", "  #  ", "  #  ", " # # ", "#   #"],
        'Y' => ["#   #", " # # ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  "],
        'Z' => ["#####", "    #", "   # ", "  #  ", " #   ", "#    ", "#####"],
        'm' => ["     ", "     ", "## # ", "# # #", "# # #", "# # #", "# # #"],
        '.' => ["     ", "     ", "     ", "     ", "     ", " ##  ", " ##  "],
        ',' => ["     ", "     ", "     ", "     ", " ##  ", "  #  ", " #   "],
        '-' => ["     ", "     ", "     ", "#####", "     ", "     ", "     "],
        '+' => ["     ", "  #  ", "  #  ", "#####", "  #  ", "  #  ", "     "],
        ':' => ["     ", " ##  ", " ##  ", "     ", " ##  ", " ##  ", "     "],
        '/' => ["    #", "    #", "   # ", "  #  ", " #   ", "#    ", "#    "],
        '%' => ["##  #", "##  #", "   # ", "  #  ", " #   ", "#  ##", "#  ##"],
        '<' => ["   # ", "  #  ", " #   ", "#    ", " #   ", "  #  ", "   # "],
        '>' => [" #   ", "  #  ", "   # ", "    #", "   # ", "  #  ", " #   "],
        '(' => ["   # ", "  #  ", " #   ", " #   ", " #   ", "  #  ", "   # "],
        ')' => [" #   ", "  #  ", "   # ", "   # ", "   # ", "  #  ", " #   "],
        '=' => ["     ", "     ", "#####", "     ", "#####", "     ", "     "],
        '_' => ["     ", "     ", "     ", "     ", "     ", "     ", "#####"],
        '#' => [" # # ", " # # ", "#####", " # # ", "#####", " # # ", " # # "],
        ' ' => ["     "; 7],
        _ => return None,
    };
    Some(g)
}

/// Whether cell (`col`, `row`) of `c`'s glyph (the box for unknown
/// characters) is ink.
pub fn ink(c: char, col: u32, row: u32) -> bool {
    let g = glyph(c).unwrap_or(BOX);
    g.get(row as usize)
        .and_then(|r| r.as_bytes().get(col as usize))
        .is_some_and(|&b| b == b'#')
}

/// Width in pixels of `text` drawn at `scale` (no trailing gap).
pub fn text_width(text: &str, scale: u32) -> u32 {
    let n = text.chars().count() as u32;
    if n == 0 {
        0
    } else {
        (n * (GLYPH_WIDTH + 1) - 1) * scale
    }
}

/// Height in pixels of a line drawn at `scale`.
pub fn text_height(scale: u32) -> u32 {
    GLYPH_HEIGHT * scale
}

/// Draws `text` with its top-left corner at (`x`, `y`) pixels, each cell a
/// `scale`×`scale` square of `color`; whatever falls outside the image is
/// clipped. Returns the number of pixels inked.
pub fn draw_text(
    img: &mut RgbImage,
    x: i64,
    y: i64,
    text: &str,
    scale: u32,
    color: [u8; 3],
) -> usize {
    let (w, h) = (i64::from(img.width()), i64::from(img.height()));
    let s = i64::from(scale);
    let mut inked = 0;
    for (k, c) in text.chars().enumerate() {
        let x0 = x + k as i64 * i64::from(GLYPH_WIDTH + 1) * s;
        for row in 0..GLYPH_HEIGHT {
            for col in 0..GLYPH_WIDTH {
                if !ink(c, col, row) {
                    continue;
                }
                for dy in 0..s {
                    for dx in 0..s {
                        let px = x0 + i64::from(col) * s + dx;
                        let py = y + i64::from(row) * s + dy;
                        if (0..w).contains(&px) && (0..h).contains(&py) {
                            img.put_pixel(px as u32, py as u32, Rgb(color));
                            inked += 1;
                        }
                    }
                }
            }
        }
    }
    inked
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_glyph_row_is_five_cells() {
        let chars = "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZm.,-+:/%<>()=_# ";
        for c in chars.chars() {
            let g = glyph(c).unwrap();
            for row in g {
                assert_eq!(row.len(), GLYPH_WIDTH as usize, "glyph {c:?} row {row:?}");
            }
        }
        assert!(glyph('\u{e9}').is_none());
        assert_eq!(glyph('a'), glyph('A'));
        assert_ne!(glyph('m'), glyph('M'));
    }
}
