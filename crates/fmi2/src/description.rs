//! What an FMU declares about itself: its variables (type, value reference, causality,
//! variability, start, unit) and the model's identity. Exporter, importer and the
//! XML writer all read this one definition.

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VarType {
    Real,
    Integer,
    Boolean,
    String,
}

impl VarType {
    /// Every type, in the order the exporter keeps its tables.
    pub const ALL: [VarType; 4] = [VarType::Real, VarType::Integer, VarType::Boolean, VarType::String];
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    Input,
    Output,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variability {
    Fixed,
    Tunable,
    Discrete,
    Continuous,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Variable {
    pub name: String,
    pub var_type: VarType,
    pub vr: u32,
    pub causality: Causality,
    pub variability: Variability,
    /// Start value (Booleans as 0/1; a String's is `start_text`). None for calculated outputs.
    pub start: Option<f64>,
    /// A String variable's start value.
    pub start_text: Option<String>,
    pub unit: Option<&'static str>,
    pub description: String,
    /// NaN is a legal value (e.g. elevation-map cells never observed); everything else
    /// must be finite.
    pub accepts_nan: bool,
}

/// A unit and its SI base-unit exponents (kg, m, s, rad).
pub type Unit = (&'static str, [i32; 4]);

/// One FMU's modelDescription.xml, as data.
#[derive(Clone, Debug)]
pub struct ModelDescription {
    pub model_name: &'static str,
    /// The shared library's name inside the .fmu.
    pub model_identifier: &'static str,
    /// One line: what the model is.
    pub description: &'static str,
    /// More prose for documentation/index.html (frames, orders).
    pub documentation: &'static str,
    /// DefaultExperiment.
    pub step_size: f64,
    pub stop_time: f64,
    pub units: &'static [Unit],
    /// Every variable, value references dense from 0 within each type.
    pub variables: Vec<Variable>,
}

impl ModelDescription {
    /// The GUID: a hash of everything an importer relies on (names, types, value
    /// references, causality, variability), so a changed interface gets a new GUID by itself.
    pub fn guid(&self) -> String {
        guid_of(&self.variables)
    }

    /// The variables of one type, sorted by value reference.
    pub fn of_type(&self, t: VarType) -> Vec<Variable> {
        let mut v: Vec<Variable> = self.variables.iter().filter(|v| v.var_type == t).cloned().collect();
        v.sort_by_key(|v| v.vr);
        v
    }

    /// One variable by type and value reference.
    pub fn lookup(&self, var_type: VarType, vr: u32) -> Option<&Variable> {
        self.variables.iter().find(|v| v.var_type == var_type && v.vr == vr)
    }

    /// Value references must be dense per type and names unique; the writer and the
    /// exporter index by value reference.
    pub fn check(&self) -> Result<(), String> {
        let mut names: Vec<&str> = self.variables.iter().map(|v| v.name.as_str()).collect();
        names.sort_unstable();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            return Err(format!("variable {} is declared twice", w[0]));
        }
        for t in VarType::ALL {
            for (i, v) in self.of_type(t).iter().enumerate() {
                if v.vr as usize != i {
                    return Err(format!("{:?} value references are not dense: {} has {} at position {i}", t, v.name, v.vr));
                }
            }
        }
        Ok(())
    }
}

/// The GUID of a variable table (see [`ModelDescription::guid`]).
pub fn guid_of(variables: &[Variable]) -> String {
    let mut text = String::new();
    for v in variables {
        text.push_str(&format!("{}|{:?}|{}|{:?}|{:?};", v.name, v.var_type, v.vr, v.causality, v.variability));
    }
    let a = fnv1a(text.as_bytes(), 0xcbf2_9ce4_8422_2325);
    let b = fnv1a(text.as_bytes(), 0x6c62_272e_07bb_0142);
    format!(
        "{{{:08x}-{:04x}-{:04x}-{:04x}-{:012x}}}",
        a >> 32,
        (a >> 16) & 0xffff,
        a & 0xffff,
        b >> 48,
        b & 0xffff_ffff_ffff
    )
}

fn fnv1a(bytes: &[u8], seed: u64) -> u64 {
    bytes.iter().fold(seed, |h, &b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn var(name: &str, vr: u32, causality: Causality) -> Variable {
        Variable {
            name: name.into(),
            var_type: VarType::Real,
            vr,
            causality,
            variability: Variability::Continuous,
            start: None,
            start_text: None,
            unit: None,
            description: String::new(),
            accepts_nan: false,
        }
    }

    fn description(variables: Vec<Variable>) -> ModelDescription {
        ModelDescription {
            model_name: "m",
            model_identifier: "m",
            description: "",
            documentation: "",
            step_size: 0.001,
            stop_time: 1.0,
            units: &[],
            variables,
        }
    }

    #[test]
    fn guid_is_braced_and_follows_the_interface() {
        let a = description(vec![var("a", 0, Causality::Input), var("b", 1, Causality::Output)]);
        let g = a.guid();
        assert_eq!(g.len(), 38);
        assert!(g.starts_with('{') && g.ends_with('}'));
        // Each thing an importer relies on changes it: a name, a value reference, a causality.
        let renamed = description(vec![var("a", 0, Causality::Input), var("c", 1, Causality::Output)]);
        let swapped = description(vec![var("a", 1, Causality::Input), var("b", 0, Causality::Output)]);
        let caus = description(vec![var("a", 0, Causality::Input), var("b", 1, Causality::Input)]);
        for other in [&renamed, &swapped, &caus] {
            assert_ne!(other.guid(), g);
        }
        // And a type, a variability.
        let mut typed = a.clone();
        typed.variables[1].var_type = VarType::Integer;
        let mut tunable = a.clone();
        tunable.variables[1].variability = Variability::Discrete;
        assert_ne!(typed.guid(), g);
        assert_ne!(tunable.guid(), g);
        // A description text, a unit or a start value is not part of the interface.
        let mut doc = a.clone();
        doc.variables[0].description = "changed".into();
        doc.variables[0].unit = Some("m");
        doc.variables[0].start = Some(1.0);
        assert_eq!(doc.guid(), g);
    }

    #[test]
    fn the_xml_writes_the_guid_and_every_variable() {
        let mut b = var("b", 0, Causality::Output);
        b.var_type = VarType::Boolean;
        let mut p = var("p<&>", 1, Causality::Parameter);
        p.variability = Variability::Fixed;
        p.start = Some(0.5);
        let d = description(vec![var("a", 0, Causality::Input), b, p]);
        let x = crate::xml(&d);
        assert!(x.contains(&format!(" guid=\"{}\" ", d.guid())), "{x}");
        assert!(x.contains(r#"<ScalarVariable name="a" valueReference="0" description="" causality="input" variability="continuous"><Real/></ScalarVariable>"#), "{x}");
        assert!(x.contains(r#"name="b" valueReference="0" description="" causality="output" variability="continuous" initial="calculated"><Boolean/>"#), "{x}");
        assert!(x.contains(r#"name="p&lt;&amp;&gt;" valueReference="1" description="" causality="parameter" variability="fixed"><Real start="0.5"/>"#), "{x}");
        // The only output is the second variable: it is both an output and an initial unknown.
        let structure = &x[x.find("<ModelStructure>").unwrap()..];
        assert_eq!(structure.matches(r#"<Unknown index="2"/>"#).count(), 2, "{structure}");
        assert_eq!(structure.matches("<Unknown ").count(), 2, "{structure}");
    }

    #[test]
    fn check_refuses_gaps_and_duplicates() {
        assert!(description(vec![var("a", 0, Causality::Input), var("b", 1, Causality::Output)]).check().is_ok());
        assert!(description(vec![var("a", 0, Causality::Input), var("b", 2, Causality::Output)]).check().is_err());
        assert!(description(vec![var("a", 0, Causality::Input), var("a", 1, Causality::Output)]).check().is_err());
        // Density is per type: every type counts from 0.
        let mut flag = var("flag", 0, Causality::Input);
        flag.var_type = VarType::Boolean;
        assert!(description(vec![var("a", 0, Causality::Input), flag.clone(), var("b", 1, Causality::Output)]).check().is_ok());
        flag.vr = 1;
        let e = description(vec![var("a", 0, Causality::Input), flag]).check().unwrap_err();
        assert!(e.contains("Boolean value references are not dense"), "{e}");
    }
}
