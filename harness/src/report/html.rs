//! The self-contained report page (`index.html`): the Markdown tables rendered to HTML and the
//! figures (SVG, with a link to the PNG), with inline CSS and no network resources.

use std::path::Path;

use super::figures::Figure;

/// One block of the page: a run (its tables) and its figures grouped by section.
#[derive(Debug, Clone, PartialEq)]
pub struct PageSection {
    /// Heading.
    pub title: String,
    /// Markdown body (the run's report.md).
    pub markdown: String,
    /// Figures of this run.
    pub figures: Vec<Figure>,
}

pub(super) fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn markdown_to_html(md: &str) -> String {
    use pulldown_cmark::{html, Options, Parser};
    let mut out = String::new();
    html::push_html(&mut out, Parser::new_ext(md, Options::ENABLE_TABLES));
    out
}

/// A path of `file` relative to `base` (both below the same directory tree), with `/`.
fn relative(file: &Path, base: &Path) -> String {
    file.strip_prefix(base)
        .unwrap_or(file)
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join("/")
}

const CSS: &str = "body{font-family:'DejaVu Sans',Helvetica,Arial,sans-serif;margin:24px auto;max-width:1500px;padding:0 16px;color:#222;line-height:1.45}\
h1{font-size:28px}h2{font-size:22px;border-bottom:1px solid #ccc;padding-bottom:4px;margin-top:40px}h3{font-size:18px}\
.tables{overflow-x:auto}table{border-collapse:collapse;font-size:12px;margin:12px 0}th,td{border:1px solid #ccc;padding:3px 6px;text-align:left;white-space:nowrap}\
th{background:#f2f2f2}figure{margin:18px 0}figure img{max-width:100%;height:auto;border:1px solid #ddd}figcaption{font-size:14px;color:#444;margin-top:4px}\
nav a{margin-right:12px}";

/// Renders the page; `base` is the directory the page is written to (links are relative to it).
pub fn render(title: &str, intro: &str, sections: &[PageSection], base: &Path) -> String {
    let mut s = String::new();
    s.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    s.push_str(&format!("<title>{}</title>\n", escape(title)));
    s.push_str(&format!("<style>{CSS}</style>\n</head>\n<body>\n"));
    s.push_str(&format!("<h1>{}</h1>\n", escape(title)));
    if !intro.is_empty() {
        s.push_str(&markdown_to_html(intro));
    }
    if sections.len() > 1 {
        s.push_str("<nav>");
        for (i, sec) in sections.iter().enumerate() {
            s.push_str(&format!("<a href=\"#run-{i}\">{}</a>", escape(&sec.title)));
        }
        s.push_str("</nav>\n");
    }
    for (i, sec) in sections.iter().enumerate() {
        s.push_str(&format!("<h2 id=\"run-{i}\">{}</h2>\n", escape(&sec.title)));
        s.push_str("<div class=\"tables\">\n");
        s.push_str(&markdown_to_html(&sec.markdown));
        s.push_str("</div>\n");
        let mut subsections: Vec<&str> = sec.figures.iter().map(|f| f.section.as_str()).collect();
        subsections.dedup();
        let mut done = std::collections::BTreeSet::new();
        for sub in subsections {
            if !done.insert(sub) {
                continue;
            }
            s.push_str(&format!("<h3>Figures: {}</h3>\n", escape(sub)));
            for f in sec.figures.iter().filter(|f| f.section == sub) {
                let svg = relative(&f.svg, base);
                let alt = escape(&f.caption);
                let (w, h) = f.size;
                match &f.png {
                    Some(png) => {
                        let png = relative(png, base);
                        s.push_str(&format!(
                            "<figure><a href=\"{png}\"><img src=\"{svg}\" width=\"{w}\" height=\"{h}\" alt=\"{alt}\"></a><figcaption>{alt} <a href=\"{png}\">PNG</a></figcaption></figure>\n"
                        ));
                    }
                    None => s.push_str(&format!(
                        "<figure><a href=\"{svg}\"><img src=\"{svg}\" width=\"{w}\" height=\"{h}\" alt=\"{alt}\"></a><figcaption>{alt}</figcaption></figure>\n"
                    )),
                }
            }
        }
    }
    s.push_str("</body>\n</html>\n");
    s
}
