//! Generated blocks in Markdown: the lines between `<!-- generated: NAME -->` and
//! `<!-- end generated -->`, each on a line of its own, belong to the generator.

use std::collections::BTreeMap;

use anyhow::{Result, bail};

const BEGIN: &str = "<!-- generated: ";
const BEGIN_TAIL: &str = " -->";
pub const END: &str = "<!-- end generated -->";

/// A generated block of a text: its name and its content (the lines between its
/// markers, each with its newline).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Block {
    pub name: String,
    pub content: String,
}

/// The name a marker line opens, if it is one.
fn opened(line: &str) -> Option<&str> {
    line.trim_end()
        .strip_prefix(BEGIN)?
        .strip_suffix(BEGIN_TAIL)
        .map(str::trim)
}

/// The generated blocks of `text`, in order. A block left open, or a marker inside a
/// block, is an error naming its line.
pub fn find(text: &str) -> Result<Vec<Block>> {
    let mut blocks = Vec::new();
    let mut open: Option<(usize, Block)> = None;
    for (index, line) in text.split_inclusive('\n').enumerate() {
        let number = index + 1;
        match (opened(line), line.trim_end() == END, open.as_mut()) {
            (Some(name), _, None) => {
                open = Some((
                    number,
                    Block {
                        name: name.to_string(),
                        content: String::new(),
                    },
                ));
            }
            (Some(_), _, Some((at, _))) => {
                bail!("line {number}: a generated block opens inside the one of line {at}")
            }
            (None, true, Some(_)) => blocks.extend(open.take().map(|(_, block)| block)),
            (None, true, None) => bail!("line {number}: an end marker without a block"),
            (None, false, Some((_, block))) => block.content.push_str(line),
            (None, false, None) => {}
        }
    }
    if let Some((at, block)) = open {
        bail!(
            "line {at}: generated block `{}` is never closed",
            block.name
        );
    }
    Ok(blocks)
}

/// `text` with each block's content replaced by `contents[name]`; a block whose
/// name has no content there keeps its own. Contents end with a newline.
pub fn fill(text: &str, contents: &BTreeMap<String, String>) -> Result<String> {
    find(text)?;
    let mut out = String::with_capacity(text.len());
    let mut skipping = false;
    for line in text.split_inclusive('\n') {
        if let Some(name) = opened(line) {
            out.push_str(line);
            if let Some(content) = contents.get(name) {
                out.push_str(content);
                if !content.ends_with('\n') {
                    out.push('\n');
                }
                skipping = true;
            }
            continue;
        }
        if line.trim_end() == END {
            skipping = false;
        }
        if !skipping {
            out.push_str(line);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const PAGE: &str = "# Title\n\
        <!-- generated: sample -->\n\
        old 1\n\
        old 2\n\
        <!-- end generated -->\n\
        text\n\
        <!-- generated: other -->\n\
        kept\n\
        <!-- end generated -->\n";

    #[test]
    fn blocks_are_found_and_filled_by_name_and_the_rest_is_kept() {
        let blocks = find(PAGE).expect("well formed");
        assert_eq!(blocks.len(), 2);
        assert_eq!(blocks[0].name, "sample");
        assert_eq!(blocks[0].content, "old 1\nold 2\n");
        let contents = BTreeMap::from([("sample".to_string(), "new".to_string())]);
        let filled = fill(PAGE, &contents).expect("fills");
        assert_eq!(
            filled,
            PAGE.replace("old 1\nold 2\n", "new\n"),
            "only the named block changes"
        );
        assert_eq!(
            fill(&filled, &contents).expect("fills"),
            filled,
            "idempotent"
        );
    }

    #[test]
    fn broken_markers_are_errors_naming_the_line() {
        let unclosed = "<!-- generated: a -->\nx\n";
        assert!(find(unclosed).unwrap_err().to_string().contains("line 1"));
        let stray = "x\n<!-- end generated -->\n";
        assert!(find(stray).unwrap_err().to_string().contains("line 2"));
        let nested = "<!-- generated: a -->\n<!-- generated: b -->\n";
        assert!(find(nested).unwrap_err().to_string().contains("line 2"));
    }
}
