//! HM3D's `<id>.semantic.txt`: a header line containing `HM3D Semantic Annotations`, then one
//! line per instance, `id,RRGGBB,"category name",region` (names may hold commas).

use crate::scene::mesh::{SceneObject, category_of_name};

/// The header HM3D's tables start with.
const HEADER: &str = "HM3D Semantic Annotations";

/// One line of the table.
#[derive(Clone, Debug, PartialEq)]
pub struct SemanticEntry {
    /// Instance id (ObjectNav goals' `object_id`).
    pub id: u16,
    /// Texel colour `0xRRGGBB` in the semantic mesh's texture.
    pub colour: u32,
    /// The annotator's name.
    pub name: String,
    /// Region (room) index.
    pub region: i32,
}

impl SemanticEntry {
    /// The scene object this line describes.
    pub fn object(&self) -> SceneObject {
        SceneObject {
            id: self.id,
            name: self.name.clone(),
            category: category_of_name(&self.name),
            region: self.region,
        }
    }
}

/// Parses a table; the error names the line and what is wrong with it.
pub fn parse_semantic_txt(text: &str) -> Result<Vec<SemanticEntry>, String> {
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, first)) if first.contains(HEADER) => {}
        _ => {
            return Err(format!(
                "the first line is not HM3D's header ('{HEADER}'); is this a semantic.txt?"
            ));
        }
    }
    let mut out = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for (n, line) in lines {
        let line = line.trim_end_matches('\r');
        if line.trim().is_empty() {
            continue;
        }
        let bad = |what: &str| {
            format!(
                "line {}: {what} (expected id,RRGGBB,\"name\",region)",
                n + 1
            )
        };
        let (id, rest) = line.split_once(',').ok_or_else(|| bad("no fields"))?;
        let (hex, rest) = rest.split_once(',').ok_or_else(|| bad("no colour"))?;
        // The name is quoted and may contain commas: it runs to the last `",`.
        let rest = rest
            .strip_prefix('"')
            .ok_or_else(|| bad("the name is not quoted"))?;
        let (name, region) = rest
            .rsplit_once("\",")
            .ok_or_else(|| bad("the name is not closed"))?;
        let id: u16 = id
            .trim()
            .parse()
            .map_err(|_| bad(&format!("id '{id}' is not a number from 0 to 65535")))?;
        if hex.len() != 6 {
            return Err(bad(&format!("colour '{hex}' is not six hex digits")));
        }
        let colour = u32::from_str_radix(hex, 16)
            .map_err(|_| bad(&format!("colour '{hex}' is not six hex digits")))?;
        let region: i32 = region
            .trim()
            .parse()
            .map_err(|_| bad(&format!("region '{region}' is not a number")))?;
        if !seen.insert(colour) {
            return Err(bad(&format!("colour {hex} is used twice")));
        }
        out.push(SemanticEntry {
            id,
            colour,
            name: name.to_string(),
            region,
        });
    }
    Ok(out)
}

/// Writes a table HM3D's readers (and [`parse_semantic_txt`]) accept.
pub fn format_semantic_txt(entries: &[SemanticEntry]) -> String {
    let mut s = format!("{HEADER}\n");
    for e in entries {
        s.push_str(&format!(
            "{},{:06X},\"{}\",{}\n",
            e.id,
            e.colour & 0xFF_FFFF,
            e.name.replace('"', "'"),
            e.region
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hm3d_lines_parse_with_commas_in_names() {
        let text =
            "HM3D Semantic Annotations\n1,C9C373,\"door\",0\n17,0A0B0C,\"table, coffee\",3\r\n";
        let e = parse_semantic_txt(text).unwrap();
        assert_eq!(e.len(), 2);
        assert_eq!(
            e[0],
            SemanticEntry {
                id: 1,
                colour: 0xC9C373,
                name: "door".into(),
                region: 0
            }
        );
        assert_eq!(e[1].name, "table, coffee");
        assert_eq!(e[1].colour, 0x0A0B0C);
        assert_eq!(e[1].region, 3);
        assert_eq!(parse_semantic_txt(&format_semantic_txt(&e)).unwrap(), e);
    }

    #[test]
    fn malformed_tables_name_the_line() {
        assert!(
            parse_semantic_txt("1,C9C373,\"door\",0")
                .unwrap_err()
                .contains("header")
        );
        let h = "HM3D Semantic Annotations\n";
        let err = |body: &str| parse_semantic_txt(&format!("{h}{body}")).unwrap_err();
        assert!(err("x,C9C373,\"door\",0").contains("line 2"));
        assert!(err("1,C9C3,\"door\",0").contains("six hex"));
        assert!(err("1,C9C373,door,0").contains("quoted"));
        assert!(err("1,C9C373,\"door\",0\n2,C9C373,\"wall\",0").contains("used twice"));
    }
}
