//! Keeping error messages readable whatever the input: a 5000-character string or a float
//! printed as 300 digits is shortened, and a long source line is shown around its column.

/// Longest word (a run of characters without a space) kept whole in a message.
pub const MAX_WORD: usize = 64;
/// Width of the source-line excerpt under a message.
pub const EXCERPT: usize = 100;

/// Shorten every word longer than `MAX_WORD` characters to its head, an ellipsis and its
/// length, so that no line of a message grows with the input.
pub fn shorten(message: &str) -> String {
    let mut out = String::with_capacity(message.len().min(4096));
    for (i, word) in message.split(' ').enumerate() {
        if i > 0 {
            out.push(' ');
        }
        let n = word.chars().count();
        if n > MAX_WORD {
            let head: String = word.chars().take(MAX_WORD / 2).collect();
            // Keep a closing quote or backtick so the quoting stays balanced.
            let tail: String = word
                .chars()
                .rev()
                .take_while(|c| matches!(c, '"' | '`' | '\'' | ',' | ')' | ']'))
                .collect::<Vec<_>>()
                .into_iter()
                .rev()
                .collect();
            out.push_str(&format!("{head}…{tail} ({n} characters)"));
        } else {
            out.push_str(word);
        }
    }
    out
}

/// The part of `line` shown under a message, and the 1-based column of `col` in it: at most
/// `EXCERPT` characters, centred on the column when the line is longer.
pub fn excerpt(line: &str, col: usize) -> (String, usize) {
    let n = line.chars().count();
    if n <= EXCERPT {
        return (line.to_string(), col);
    }
    let start = col.saturating_sub(EXCERPT / 2 + 1).min(n - EXCERPT);
    let body: String = line.chars().skip(start).take(EXCERPT).collect();
    let (lead, shift) = if start > 0 { ("…", 1) } else { ("", 0) };
    let trail = if start + EXCERPT < n { "…" } else { "" };
    (format!("{lead}{body}{trail}"), col - start + shift)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_words_are_cut_and_counted() {
        let m = format!("got \"{}\" here", "x".repeat(5000));
        let s = shorten(&m);
        assert!(s.len() < 120, "{s}");
        assert!(s.contains("(5002 characters)"), "{s}");
        assert!(s.starts_with("got \"xxx"), "{s}");
        assert!(s.contains("…\" "), "the closing quote is kept: {s}");
        assert!(s.ends_with(" here"));
        let f = format!("floating point `1{}`, expected", "0".repeat(300));
        assert!(shorten(&f).len() < 120);
        assert_eq!(shorten("a short message"), "a short message");
    }

    #[test]
    fn excerpt_keeps_the_column_in_view() {
        let line = format!("{}X{}", "a".repeat(3000), "b".repeat(3000));
        let (e, c) = excerpt(&line, 3001);
        assert!(e.chars().count() <= EXCERPT + 2);
        assert_eq!(e.chars().nth(c - 1), Some('X'), "{e} {c}");
        let (e, c) = excerpt(&line, 2);
        assert!(e.starts_with("aa") && e.ends_with('…'));
        assert_eq!(c, 2);
        let (e, c) = excerpt(&line, 6001);
        assert_eq!(e.chars().nth(c - 1), Some('b'));
        assert_eq!(excerpt("short", 3), ("short".to_string(), 3));
    }
}
