//! modelDescription.xml and documentation/index.html, written from a [`ModelDescription`].

use crate::description::{Causality, ModelDescription, VarType, Variability, Variable};
use std::fmt::Write;

/// Log categories the FMU declares; the FMU logs under exactly these names.
pub const LOG_CATEGORIES: &[(&str, &str)] = &[
    ("logEvents", "State changes and other events"),
    ("logStatusWarning", "Messages with status fmi2Warning"),
    ("logStatusDiscard", "Messages with status fmi2Discard"),
    ("logStatusError", "Messages with status fmi2Error"),
    ("logStatusFatal", "Messages with status fmi2Fatal"),
    ("logAll", "Every message"),
];

/// `s` as XML attribute or text content.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn causality(c: Causality) -> &'static str {
    match c {
        Causality::Parameter => "parameter",
        Causality::Input => "input",
        Causality::Output => "output",
    }
}

fn variability(v: Variability) -> &'static str {
    match v {
        Variability::Fixed => "fixed",
        Variability::Tunable => "tunable",
        Variability::Discrete => "discrete",
        Variability::Continuous => "continuous",
    }
}

fn type_element(v: &Variable) -> String {
    let start = |s: String| format!(" start=\"{s}\"");
    match v.var_type {
        VarType::Real => {
            let unit = v.unit.map(|u| format!(" unit=\"{u}\"")).unwrap_or_default();
            let s = v.start.map(|x| start(format!("{x:?}"))).unwrap_or_default();
            format!("<Real{unit}{s}/>")
        }
        VarType::Integer => format!("<Integer{}/>", v.start.map(|x| start(format!("{}", x as i64))).unwrap_or_default()),
        VarType::Boolean => format!(
            "<Boolean{}/>",
            v.start.map(|x| start((if x != 0.0 { "true" } else { "false" }).into())).unwrap_or_default()
        ),
        VarType::String => format!("<String{}/>", v.start_text.as_deref().map(|x| start(escape(x))).unwrap_or_default()),
    }
}

/// The complete modelDescription.xml.
pub fn xml(d: &ModelDescription) -> String {
    let vars = &d.variables;
    let mut x = String::new();
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        x,
        r#"<fmiModelDescription fmiVersion="2.0" modelName="{}" guid="{}" description="{}" generationTool="hyq-vfa fmi2 {}" variableNamingConvention="structured" numberOfEventIndicators="0">"#,
        escape(d.model_name),
        d.guid(),
        escape(d.description),
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(
        x,
        r#"  <CoSimulation modelIdentifier="{}" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true"/>"#,
        d.model_identifier
    );
    let _ = writeln!(x, "  <UnitDefinitions>");
    for (name, [kg, m, s, rad]) in d.units {
        let mut attrs = String::new();
        for (k, e) in [("kg", kg), ("m", m), ("s", s), ("rad", rad)] {
            if *e != 0 {
                let _ = write!(attrs, " {k}=\"{e}\"");
            }
        }
        let _ = writeln!(x, "    <Unit name=\"{name}\"><BaseUnit{attrs}/></Unit>");
    }
    let _ = writeln!(x, "  </UnitDefinitions>");
    let _ = writeln!(x, "  <LogCategories>");
    for (name, desc) in LOG_CATEGORIES {
        let _ = writeln!(x, "    <Category name=\"{name}\" description=\"{}\"/>", escape(desc));
    }
    let _ = writeln!(x, "  </LogCategories>");
    let _ = writeln!(x, "  <DefaultExperiment startTime=\"0\" stopTime=\"{}\" stepSize=\"{}\"/>", d.stop_time, d.step_size);
    let _ = writeln!(x, "  <ModelVariables>");
    for (i, v) in vars.iter().enumerate() {
        let initial = if v.causality == Causality::Output { " initial=\"calculated\"" } else { "" };
        let _ = writeln!(
            x,
            "    <!-- {} --><ScalarVariable name=\"{}\" valueReference=\"{}\" description=\"{}\" causality=\"{}\" variability=\"{}\"{initial}>{}</ScalarVariable>",
            i + 1,
            escape(&v.name),
            v.vr,
            escape(&v.description),
            causality(v.causality),
            variability(v.variability),
            type_element(v)
        );
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let _ = writeln!(x, "  <ModelStructure>");
    let outputs: Vec<usize> =
        vars.iter().enumerate().filter(|(_, v)| v.causality == Causality::Output).map(|(i, _)| i + 1).collect();
    for section in ["Outputs", "InitialUnknowns"] {
        let _ = writeln!(x, "    <{section}>");
        for i in &outputs {
            let _ = writeln!(x, "      <Unknown index=\"{i}\"/>");
        }
        let _ = writeln!(x, "    </{section}>");
    }
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "</fmiModelDescription>");
    x
}

/// documentation/index.html: what the FMU is and every variable.
pub fn documentation_html(d: &ModelDescription) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>{name}</title></head><body>\
         <h1>{name}</h1><p>{}. GUID {}. Default step {} s. {}</p>\
         <table border=\"1\"><tr><th>name</th><th>type</th><th>vr</th><th>causality</th>\
         <th>start</th><th>unit</th><th>description</th></tr>",
        escape(d.description),
        d.guid(),
        d.step_size,
        escape(d.documentation),
        name = escape(d.model_name),
    );
    for v in &d.variables {
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{:?}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            escape(&v.name),
            v.var_type,
            v.vr,
            causality(v.causality),
            v.start.map(|s| format!("{s}")).unwrap_or_default(),
            v.unit.unwrap_or(""),
            escape(&v.description)
        );
    }
    h.push_str("</table></body></html>\n");
    h
}
