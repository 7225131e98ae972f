//! Being written (sensor models).
