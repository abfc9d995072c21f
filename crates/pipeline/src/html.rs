//! A small static-HTML writer: escaped text, tables, figures, relative links.
//!
//! Pages open from the file system with no server and make no network request: every `src` and
//! `href` is a path relative to the page (checked by [`Page::figure`] and [`Page::link`]), the
//! style sheet is inline, and there is no script from elsewhere. A page's bytes depend only on
//! what was added to it (no date, no absolute path), so two runs that write the same results
//! write the same page.

use std::fmt::Write as _;

/// Escapes `&`, `<`, `>`, `"` and `'` for text and attribute values.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// Whether `path` is a relative path inside the page's folder tree: no scheme (`http:`,
/// `file:`, …), no leading `/`, no `..` component, no backslash.
pub fn is_local_relative(path: &str) -> bool {
    !path.is_empty()
        && !path.starts_with('/')
        && !path.contains(':')
        && !path.contains('\\')
        && path.split('/').all(|c| c != ".." && !c.is_empty())
}

/// Encodes a relative path for an attribute: each component percent-encoded where it is not
/// an unreserved URL character.
fn encode_path(path: &str) -> String {
    let mut out = String::with_capacity(path.len());
    for b in path.bytes() {
        match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.' | b'~' | b'/' => {
                out.push(char::from(b));
            }
            _ => {
                let _ = write!(out, "%{b:02X}");
            }
        }
    }
    out
}

/// One cell of a [`Page::table`]: text, or a number shown right-aligned.
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    Text(String),
    /// A number, shown with the given number of decimals; `None` as an em dash.
    Number(Option<f64>, usize),
}

impl From<&str> for Cell {
    fn from(s: &str) -> Self {
        Cell::Text(s.to_owned())
    }
}

impl From<String> for Cell {
    fn from(s: String) -> Self {
        Cell::Text(s)
    }
}

/// A figure of a [`Page::gallery`]: a local image with a caption.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Relative path of the image.
    pub src: String,
    /// Alternative text and caption.
    pub caption: String,
}

/// An HTML page under construction.
#[derive(Debug, Clone)]
pub struct Page {
    body: String,
    title: String,
    /// Relative paths of every image and link, in order of appearance.
    references: Vec<String>,
}

/// A path given to the page that is not a local relative path.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the page may only refer to files beside it, not to {path:?}")]
pub struct NotLocal {
    pub path: String,
}

const STYLE: &str = "body{font-family:sans-serif;margin:2em auto;max-width:72em;padding:0 1em;\
color:#222;background:#fff}h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;margin-top:2em}\
table{border-collapse:collapse;margin:0.5em 0 1em}td,th{border:1px solid #ccc;padding:0.2em 0.6em}\
th{background:#f3f3f3}td.n{text-align:right;font-variant-numeric:tabular-nums}\
.gallery{display:flex;flex-wrap:wrap;gap:1em}.gallery figure{max-width:calc(50% - 1em)}figure{margin:0}figure img{display:block;\
max-width:100%;border:1px solid #ddd}figcaption{font-size:0.9em;color:#555;max-width:24em}\
img.wide{max-width:100%}code{background:#f6f6f6;padding:0 0.2em}";

impl Page {
    /// An empty page with this title (also its first heading).
    pub fn new(title: &str) -> Self {
        let mut page = Self {
            body: String::new(),
            title: title.to_owned(),
            references: Vec::new(),
        };
        let _ = writeln!(page.body, "<h1>{}</h1>", escape(title));
        page
    }

    /// A section heading.
    pub fn heading(&mut self, text: &str) -> &mut Self {
        let _ = writeln!(self.body, "<h2>{}</h2>", escape(text));
        self
    }

    /// A smaller heading inside a section.
    pub fn subheading(&mut self, text: &str) -> &mut Self {
        let _ = writeln!(self.body, "<h3>{}</h3>", escape(text));
        self
    }

    /// A paragraph of plain text.
    pub fn paragraph(&mut self, text: &str) -> &mut Self {
        let _ = writeln!(self.body, "<p>{}</p>", escape(text));
        self
    }

    /// A bulleted list of plain-text items.
    pub fn list<S: AsRef<str>>(&mut self, items: &[S]) -> &mut Self {
        self.body.push_str("<ul>\n");
        for item in items {
            let _ = writeln!(self.body, "<li>{}</li>", escape(item.as_ref()));
        }
        self.body.push_str("</ul>\n");
        self
    }

    /// A preformatted block (a file's text, a command).
    pub fn preformatted(&mut self, text: &str) -> &mut Self {
        let _ = writeln!(self.body, "<pre>{}</pre>", escape(text));
        self
    }

    /// A table with a header row.
    pub fn table(&mut self, header: &[&str], rows: &[Vec<Cell>]) -> &mut Self {
        self.body.push_str("<table>\n<tr>");
        for h in header {
            let _ = write!(self.body, "<th>{}</th>", escape(h));
        }
        self.body.push_str("</tr>\n");
        for row in rows {
            self.body.push_str("<tr>");
            for cell in row {
                match cell {
                    Cell::Text(t) => {
                        let _ = write!(self.body, "<td>{}</td>", escape(t));
                    }
                    Cell::Number(Some(v), decimals) if v.is_finite() => {
                        let _ = write!(self.body, "<td class=\"n\">{v:.decimals$}</td>");
                    }
                    Cell::Number(..) => self.body.push_str("<td class=\"n\">—</td>"),
                }
            }
            self.body.push_str("</tr>\n");
        }
        self.body.push_str("</table>\n");
        self
    }

    /// Images side by side, each with its caption.
    pub fn gallery(&mut self, figures: &[Figure]) -> Result<&mut Self, NotLocal> {
        self.body.push_str("<div class=\"gallery\">\n");
        for f in figures {
            let src = self.reference(&f.src)?;
            let caption = escape(&f.caption);
            let _ = writeln!(
                self.body,
                "<figure><img src=\"{src}\" alt=\"{caption}\"><figcaption>{caption}</figcaption></figure>"
            );
        }
        self.body.push_str("</div>\n");
        Ok(self)
    }

    /// One image across the page.
    pub fn figure(&mut self, src: &str, caption: &str) -> Result<&mut Self, NotLocal> {
        let src = self.reference(src)?;
        let caption = escape(caption);
        let _ = writeln!(
            self.body,
            "<figure><img class=\"wide\" src=\"{src}\" alt=\"{caption}\"><figcaption>{caption}</figcaption></figure>"
        );
        Ok(self)
    }

    /// A paragraph holding a link to a local file.
    pub fn link(&mut self, href: &str, text: &str) -> Result<&mut Self, NotLocal> {
        let href = self.reference(href)?;
        let _ = writeln!(self.body, "<p><a href=\"{href}\">{}</a></p>", escape(text));
        Ok(self)
    }

    /// A paragraph of links to local files, `(href, text)`, after a lead-in text.
    pub fn links(&mut self, lead: &str, links: &[(String, String)]) -> Result<&mut Self, NotLocal> {
        let mut parts = Vec::with_capacity(links.len());
        for (href, text) in links {
            let href = self.reference(href)?;
            parts.push(format!("<a href=\"{href}\">{}</a>", escape(text)));
        }
        let _ = writeln!(self.body, "<p>{} {}</p>", escape(lead), parts.join(" · "));
        Ok(self)
    }

    fn reference(&mut self, path: &str) -> Result<String, NotLocal> {
        if !is_local_relative(path) {
            return Err(NotLocal {
                path: path.to_owned(),
            });
        }
        self.references.push(path.to_owned());
        Ok(encode_path(path))
    }

    /// Every local file the page refers to, as given (not encoded), in order.
    pub fn references(&self) -> &[String] {
        &self.references
    }

    /// The whole document.
    pub fn finish(&self) -> String {
        format!(
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
             <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
             <title>{}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n{}</body>\n</html>\n",
            escape(&self.title),
            self.body
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_markup_and_quotes() {
        assert_eq!(
            escape("a<b>&\"c'"),
            "a&lt;b&gt;&amp;&quot;c&#39;".to_string()
        );
        assert_eq!(escape("pliable–stiff 剛軟"), "pliable–stiff 剛軟");
    }

    #[test]
    fn only_local_relative_paths_are_accepted() {
        for ok in ["a.png", "stimuli/s1/preview.png", "x y/ü.png"] {
            assert!(is_local_relative(ok), "{ok}");
        }
        for bad in [
            "",
            "/etc/passwd",
            "../up.png",
            "a/../b.png",
            "http://example.com/a.png",
            "file:///tmp/a.png",
            "C:\\a.png",
            "a//b.png",
        ] {
            assert!(!is_local_relative(bad), "{bad}");
        }
        let mut page = Page::new("t");
        assert_eq!(
            page.figure("https://x/a.png", "a").err(),
            Some(NotLocal {
                path: "https://x/a.png".into()
            })
        );
        assert!(page.references().is_empty());
    }

    #[test]
    fn a_page_lists_what_it_refers_to_and_encodes_it() {
        let mut page = Page::new("Demo <1>");
        page.gallery(&[Figure {
            src: "stimuli/s 1/preview.png".into(),
            caption: "s1 \"heavy\"".into(),
        }])
        .expect("test");
        page.link("model/model.json", "model").expect("test");
        page.table(
            &["term", "F"],
            &[
                vec![Cell::from("main"), Cell::Number(Some(12.3456), 2)],
                vec![Cell::from("error"), Cell::Number(None, 2)],
            ],
        );
        let html = page.finish();
        assert_eq!(
            page.references(),
            ["stimuli/s 1/preview.png", "model/model.json"]
        );
        assert!(html.contains("src=\"stimuli/s%201/preview.png\""), "{html}");
        assert!(html.contains("<title>Demo &lt;1&gt;</title>"));
        assert!(html.contains("alt=\"s1 &quot;heavy&quot;\""));
        assert!(html.contains("<td class=\"n\">12.35</td>"));
        assert!(html.contains("<td class=\"n\">—</td>"));
        assert!(!html.contains("http"), "no network reference: {html}");
    }

    #[test]
    fn non_finite_numbers_show_as_a_dash() {
        let mut page = Page::new("t");
        page.table(&["x"], &[vec![Cell::Number(Some(f64::NAN), 3)]]);
        assert!(page.finish().contains("<td class=\"n\">—</td>"));
    }
}
