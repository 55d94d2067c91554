//! Pieces of XML writing that the FMI 2.0 and FMI 3.0 writers share, so that a fix to the
//! number format or to an element both versions define identically lands in both.

use crate::{BaseUnit, DefaultExperiment, LogCategory};
use quick_xml::events::{BytesDecl, BytesEnd, BytesStart, Event};
use quick_xml::Writer;

/// Shortest decimal text that parses back to the same `f64` (Rust's `Display` for floats
/// guarantees the round trip); infinities are written the way the XML Schema `double` type
/// spells them.
pub(crate) fn real(x: f64) -> String {
    if x == f64::INFINITY {
        "INF".into()
    } else if x == f64::NEG_INFINITY {
        "-INF".into()
    } else {
        format!("{x:?}")
    }
}

pub(crate) fn flag(b: bool) -> &'static str {
    if b {
        "true"
    } else {
        "false"
    }
}

/// Items joined by single spaces: the lexical form of an XML Schema list type
/// (`dependencies`, FMI 3.0 array `start` values).
pub(crate) fn list<T: ToString>(items: impl IntoIterator<Item = T>) -> String {
    let text: Vec<String> = items.into_iter().map(|x| x.to_string()).collect();
    text.join(" ")
}

/// An indented document being written into memory; quick-xml escapes attribute values.
pub(crate) struct Doc {
    w: Writer<Vec<u8>>,
}

impl Doc {
    /// A document that already holds the UTF-8 XML declaration.
    pub(crate) fn new() -> Self {
        let mut doc = Doc {
            w: Writer::new_with_indent(Vec::new(), b' ', 2),
        };
        doc.emit(Event::Decl(BytesDecl::new("1.0", Some("UTF-8"), None)));
        doc
    }

    pub(crate) fn emit(&mut self, event: Event<'_>) {
        // Writing into a Vec<u8> cannot fail.
        self.w.write_event(event).expect("write to memory");
    }

    pub(crate) fn empty(&mut self, tag: BytesStart<'_>) {
        self.emit(Event::Empty(tag));
    }

    pub(crate) fn open(&mut self, tag: BytesStart<'_>) {
        self.emit(Event::Start(tag));
    }

    pub(crate) fn close(&mut self, name: &str) {
        self.emit(Event::End(BytesEnd::new(name)));
    }

    /// `<name>` holding what `body` writes, so that an element cannot be left unclosed.
    pub(crate) fn within(&mut self, name: &str, body: impl FnOnce(&mut Doc)) {
        self.open(BytesStart::new(name));
        body(self);
        self.close(name);
    }

    /// The text, ending in a newline so that the file is a well-formed text file.
    pub(crate) fn finish(self) -> String {
        let mut bytes = self.w.into_inner();
        bytes.push(b'\n');
        String::from_utf8(bytes).expect("quick-xml writes UTF-8")
    }
}

/// The root element `<fmiModelDescription>` of either version: `fmiVersion`, `modelName`,
/// the identity attribute (FMI 2.0's `guid`, FMI 3.0's `instantiationToken`), then the
/// attributes both versions share, in the schemas' order.
pub(crate) fn root<'a>(
    fmi_version: &'a str,
    model_name: &'a str,
    identity: (&'a str, &'a str),
    shared: [&'a str; 5],
) -> BytesStart<'a> {
    let mut root = BytesStart::new("fmiModelDescription");
    root.push_attribute(("fmiVersion", fmi_version));
    root.push_attribute(("modelName", model_name));
    root.push_attribute(identity);
    let names = [
        "description",
        "author",
        "version",
        "license",
        "generationTool",
    ];
    for (name, value) in names.into_iter().zip(shared) {
        root.push_attribute((name, value));
    }
    root.push_attribute(("variableNamingConvention", "structured"));
    root
}

/// `<BaseUnit>` with only the non-zero exponents: both versions default every exponent to 0
/// and list the same symbols in the same order.
pub(crate) fn base_unit(doc: &mut Doc, b: BaseUnit) {
    let mut base = BytesStart::new("BaseUnit");
    for (name, exponent) in [
        ("kg", b.kg),
        ("m", b.m),
        ("s", b.s),
        ("A", b.a),
        ("K", b.k),
        ("mol", b.mol),
        ("cd", b.cd),
        ("rad", b.rad),
    ] {
        if exponent != 0 {
            base.push_attribute((name, exponent.to_string().as_str()));
        }
    }
    doc.empty(base);
}

/// `<LogCategories>`, omitted when empty because both schemas require at least one
/// `<Category>` inside it.
pub(crate) fn log_categories(doc: &mut Doc, categories: &[LogCategory]) {
    if categories.is_empty() {
        return;
    }
    doc.within("LogCategories", |doc| {
        for c in categories {
            let mut tag = BytesStart::new("Category");
            tag.push_attribute(("name", c.name.as_str()));
            tag.push_attribute(("description", c.description.as_str()));
            doc.empty(tag);
        }
    });
}

/// `<DefaultExperiment>`, which has the same attributes in FMI 2.0 and 3.0.
pub(crate) fn default_experiment(doc: &mut Doc, experiment: Option<&DefaultExperiment>) {
    let Some(e) = experiment else {
        return;
    };
    let mut tag = BytesStart::new("DefaultExperiment");
    tag.push_attribute(("startTime", real(e.start_time).as_str()));
    tag.push_attribute(("stopTime", real(e.stop_time).as_str()));
    if let Some(tol) = e.tolerance {
        tag.push_attribute(("tolerance", real(tol).as_str()));
    }
    tag.push_attribute(("stepSize", real(e.step_size).as_str()));
    doc.empty(tag);
}

/// The end of the document, which both versions order alike: `<LogCategories>`,
/// `<DefaultExperiment>`, `<ModelVariables>` (one `variable` call each), `<ModelStructure>`
/// (what `structure` writes), then the closed root.
pub(crate) fn finish_document<V>(
    mut doc: Doc,
    categories: &[LogCategory],
    experiment: Option<&DefaultExperiment>,
    variables: &[V],
    variable: fn(&mut Doc, &V),
    structure: impl FnOnce(&mut Doc),
) -> String {
    log_categories(&mut doc, categories);
    default_experiment(&mut doc, experiment);
    doc.within("ModelVariables", |doc| {
        for v in variables {
            variable(doc, v);
        }
    });
    doc.within("ModelStructure", structure);
    doc.close("fmiModelDescription");
    doc.finish()
}
