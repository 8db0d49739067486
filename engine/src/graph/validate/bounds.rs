//! Size and depth limits checked on the raw text before any YAML parser sees it, so that a
//! hostile or runaway file is refused in one linear pass.

/// Largest graph file accepted. The shipped pipelines are a few KiB; 4 MiB leaves room for
/// generated graphs while keeping parsing well under a second.
pub const MAX_GRAPH_BYTES: usize = 4 << 20;

/// Deepest nesting accepted (block indentation levels plus flow brackets). The shipped graphs
/// nest about 8 deep; recursive-descent parsers and the line locator cost grows with depth.
pub const MAX_GRAPH_DEPTH: usize = 64;

/// Most iterations an `iterate` scope may ask for (the paper's K is 5); a typo such as
/// `times: 50000` is an error rather than an hour of rendering.
pub const MAX_ITERATIONS: u64 = 10_000;

pub(super) fn size_message(len: usize) -> String {
    format!(
        "it is {len} bytes; graph files are limited to {} MiB",
        MAX_GRAPH_BYTES >> 20
    )
}

/// One linear pass over the text that refuses oversized or too deeply nested input before any
/// parser sees it. Returns the offending line where there is one.
pub(super) fn check_bounds(text: &str) -> Result<(), (Option<usize>, String)> {
    if text.len() > MAX_GRAPH_BYTES {
        return Err((None, size_message(text.len())));
    }
    let mut indents: Vec<usize> = Vec::new();
    let mut flow = 0usize;
    for (i, line) in text.lines().enumerate() {
        let body = line.trim_start();
        if body.is_empty() || body.starts_with('#') {
            continue;
        }
        if flow == 0 {
            let indent = line.len() - body.len();
            while indents.last().is_some_and(|&d| d >= indent) {
                indents.pop();
            }
            indents.push(indent);
            // `- - - x` nests sequences on one line.
            let dashes = body
                .split(' ')
                .take_while(|t| *t == "-")
                .count()
                .saturating_sub(1);
            if indents.len() + dashes > MAX_GRAPH_DEPTH {
                return Err((
                    Some(i + 1),
                    format!("nested deeper than {MAX_GRAPH_DEPTH} levels"),
                ));
            }
        }
        // A quote opens a quoted scalar only at the start of a token, as in YAML (the `'` of a
        // plain `it's` does not), so quotes cannot hide brackets the parser will see.
        let mut quote: Option<char> = None;
        let mut prev = ' ';
        for c in body.chars() {
            match (quote, c) {
                (Some(q), c) if c == q => quote = None,
                (Some(_), _) => {}
                (None, '\'' | '"') if " \t{[,:".contains(prev) => quote = Some(c),
                (None, '#') if prev == ' ' || prev == '\t' => break,
                (None, '{' | '[') => {
                    flow += 1;
                    if indents.len() + flow > MAX_GRAPH_DEPTH {
                        return Err((
                            Some(i + 1),
                            format!("nested deeper than {MAX_GRAPH_DEPTH} levels"),
                        ));
                    }
                }
                (None, '}' | ']') => flow = flow.saturating_sub(1),
                _ => {}
            }
            prev = c;
        }
    }
    Ok(())
}
