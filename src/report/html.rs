//! Minimal, dependency-free HTML for the reports: a page of sections with figures and tables.
//! Every text is escaped; figures are referenced by file name (PNG inline, SVG linked).

/// Escapes `&`, `<`, `>` and `"`.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// An HTML table from a header and rows of cell texts (escaped).
pub fn table(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut s = String::from("<table>\n<tr>");
    for h in header {
        s.push_str(&format!("<th>{}</th>", escape(h)));
    }
    s.push_str("</tr>\n");
    for r in rows {
        s.push_str("<tr>");
        for c in r {
            s.push_str(&format!("<td>{}</td>", escape(c)));
        }
        s.push_str("</tr>\n");
    }
    s.push_str("</table>\n");
    s
}

/// A figure reference: `name.png` shown, `name.svg` linked, with a caption (escaped); the
/// figure's id is its name, so `#name` links to it.
pub fn figure(name: &str, caption: &str) -> String {
    let n = escape(name);
    format!(
        "<figure id=\"{n}\"><a href=\"{n}.svg\"><img src=\"{n}.png\" alt=\"{c}\" width=\"800\"></a><figcaption>{c} (<a href=\"{n}.svg\">SVG</a>)</figcaption></figure>\n",
        c = escape(caption)
    )
}

/// A rendered picture (PNG only, shown at its own size up to the page width) with a caption;
/// its id is its name.
pub fn picture(name: &str, caption: &str) -> String {
    let n = escape(name);
    format!(
        "<figure id=\"{n}\"><img src=\"{n}.png\" alt=\"{c}\" style=\"max-width: 100%\"><figcaption>{c}</figcaption></figure>\n",
        c = escape(caption)
    )
}

/// A paragraph of escaped text.
pub fn para(text: &str) -> String {
    format!("<p>{}</p>\n", escape(text))
}

/// A whole page: title and body HTML (already built from the helpers above).
pub fn page(title: &str, body: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{t}</title>\n<style>\n\
body {{ font-family: sans-serif; max-width: 1000px; margin: 2em auto; color: #222; }}\n\
table {{ border-collapse: collapse; margin: 1em 0; }}\n\
td, th {{ border: 1px solid #bbb; padding: 3px 8px; text-align: right; }}\n\
th {{ background: #eee; }}\n\
figure {{ margin: 1.5em 0; }}\n\
figcaption {{ color: #555; font-size: 0.9em; }}\n\
</style>\n</head>\n<body>\n<h1>{t}</h1>\n{body}</body>\n</html>\n",
        t = escape(title)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_and_builds() {
        assert_eq!(escape("a<b & \"c\">"), "a&lt;b &amp; &quot;c&quot;&gt;");
        let t = table(&["k", "mean"], &[vec!["1".into(), "0.5".into()]]);
        assert!(t.contains("<th>mean</th>") && t.contains("<td>0.5</td>"));
        let p = page("R <1>", &figure("fig5", "PCA vs NLPCA"));
        assert!(
            p.contains("<title>R &lt;1&gt;</title>")
                && p.contains("fig5.png")
                && p.contains("fig5.svg")
                && p.contains("id=\"fig5\"")
        );
        let q = picture("fig12d", "worst <pose>");
        assert!(
            q.contains("fig12d.png") && !q.contains(".svg") && q.contains("worst &lt;pose&gt;")
        );
    }
}
