//! Bounded echoes of what a user wrote: an error names the input it refuses without
//! repeating all of it (a 100 KB `--set` value is not a message anyone can read).

/// `text` quoted, whole when short, else its first 40 characters and its length in bytes.
pub fn quoted(text: &str) -> String {
    const SHOWN: usize = 40;
    match text.char_indices().nth(SHOWN) {
        None => format!("{text:?}"),
        Some((end, _)) => format!("{:?}... ({} bytes)", &text[..end], text.len()),
    }
}

/// A message that may contain the input (a parser's error quotes the line it stopped at):
/// whole when under 400 characters, else its first 400 and its length in bytes.
pub fn bounded(message: &str) -> String {
    const SHOWN: usize = 400;
    match message.char_indices().nth(SHOWN) {
        None => message.to_string(),
        Some((end, _)) => format!("{}... ({} bytes in all)", &message[..end], message.len()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_text_is_whole_and_long_text_is_cut_at_a_character() {
        assert_eq!(quoted("v2"), "\"v2\"");
        let long = "é".repeat(100_000);
        let q = quoted(&long);
        assert!(q.ends_with("... (200000 bytes)"), "{q}");
        assert!(q.len() < 120);
        assert_eq!(bounded("short"), "short");
        let b = bounded(&long);
        assert!(
            b.ends_with("... (200000 bytes in all)") && b.len() < 900,
            "{b}"
        );
    }
}
