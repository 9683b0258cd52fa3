//! A study's rows as a Parquet file (pandas, polars and arrow read it): one column per
//! row field and one per sampled factor (dots in factor names become underscores; a
//! factor a row lacks, as a mixed study's other families' dimensions, is null).

use super::trial::Row;
use anyhow::{Context, Result};
use parquet::data_type::{ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::parser::parse_message_type;
use std::collections::BTreeSet;
use std::path::Path;
use std::sync::Arc;

enum Values {
    Int(Vec<i64>),
    Text(Vec<Option<String>>),
    Real(Vec<Option<f64>>),
}

struct Column {
    name: String,
    required: bool,
    values: Values,
}

fn columns(rows: &[Row]) -> Vec<Column> {
    let text = |name: &str, f: &dyn Fn(&Row) -> Option<String>| Column { name: name.into(), required: rows.iter().all(|r| f(r).is_some()), values: Values::Text(rows.iter().map(f).collect()) };
    let real = |name: &str, f: &dyn Fn(&Row) -> Option<f64>| Column { name: name.into(), required: rows.iter().all(|r| f(r).is_some()), values: Values::Real(rows.iter().map(f).collect()) };
    let mut c = vec![
        Column { name: "trial".into(), required: true, values: Values::Int(rows.iter().map(|r| r.trial as i64).collect()) },
        text("mode", &|r| Some(r.mode.clone())),
        text("family", &|r| Some(r.family.clone())),
        text("outcome", &|r| serde_json::to_value(r.outcome).ok().and_then(|v| v.as_str().map(String::from))),
        text("reason", &|r| r.reason.clone()),
        real("duration", &|r| Some(r.duration)),
        real("simulated", &|r| Some(r.simulated)),
        real("progress_m", &|r| Some(r.progress_m)),
        real("course_length", &|r| Some(r.course_length)),
        real("speed_mean", &|r| Some(r.speed_mean)),
        real("roll_max_deg", &|r| Some(r.roll_max_deg)),
        real("pitch_max_deg", &|r| Some(r.pitch_max_deg)),
        real("startup_s", &|r| Some(r.startup_s)),
        real("scene_s", &|r| Some(r.scene_s)),
        real("loop_step_us", &|r| Some(r.loop_step_us)),
        real("physics_step_us", &|r| Some(r.physics_step_us)),
        real("wall_s", &|r| Some(r.wall_s)),
        real("map_rmse_m", &|r| r.map_rmse_m),
        real("slip_mean_mm", &|r| r.slip_mean_mm),
        real("slip_max_mm", &|r| r.slip_max_mm),
        real("heading_drift_deg", &|r| r.heading_drift_deg),
    ];
    let names: BTreeSet<&String> = rows.iter().flat_map(|r| r.factors.keys()).collect();
    for n in names {
        c.push(real(&n.replace('.', "_"), &|r| r.factors.get(n).copied()));
    }
    c
}

/// Write `rows` to `path` (one row group; the JSON lines are the journal written as
/// trials end, this file is rewritten from them).
pub fn write(path: &Path, rows: &[Row]) -> Result<()> {
    let cols = columns(rows);
    let mut message = String::from("message study_row {\n");
    for c in &cols {
        let rep = if c.required { "REQUIRED" } else { "OPTIONAL" };
        let ty = match c.values {
            Values::Int(_) => "INT64",
            Values::Text(_) => "BYTE_ARRAY",
            Values::Real(_) => "DOUBLE",
        };
        let ann = if matches!(c.values, Values::Text(_)) { " (UTF8)" } else { "" };
        message.push_str(&format!("  {rep} {ty} {}{ann};\n", c.name));
    }
    message.push('}');
    let schema = Arc::new(parse_message_type(&message).context("the rows' Parquet schema")?);
    let tmp = path.with_extension("parquet.tmp");
    let file = std::fs::File::create(&tmp).with_context(|| format!("cannot write {}", tmp.display()))?;
    let mut writer = SerializedFileWriter::new(file, schema, Arc::new(WriterProperties::builder().build()))?;
    let mut group = writer.next_row_group()?;
    let mut i = 0;
    while let Some(mut col) = group.next_column()? {
        let c = &cols[i];
        let levels: Option<Vec<i16>> = (!c.required).then(|| match &c.values {
            Values::Text(v) => v.iter().map(|x| x.is_some() as i16).collect(),
            Values::Real(v) => v.iter().map(|x| x.is_some() as i16).collect(),
            Values::Int(v) => vec![1; v.len()],
        });
        match &c.values {
            Values::Int(v) => {
                col.typed::<Int64Type>().write_batch(v, levels.as_deref(), None)?;
            }
            Values::Text(v) => {
                let present: Vec<ByteArray> = v.iter().flatten().map(|s| ByteArray::from(s.as_str())).collect();
                col.typed::<ByteArrayType>().write_batch(&present, levels.as_deref(), None)?;
            }
            Values::Real(v) => {
                let present: Vec<f64> = v.iter().flatten().copied().collect();
                col.typed::<DoubleType>().write_batch(&present, levels.as_deref(), None)?;
            }
        }
        col.close()?;
        i += 1;
    }
    group.close()?;
    writer.close()?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::trial::Outcome;
    use parquet::file::reader::{FileReader, SerializedFileReader};

    #[test]
    fn rows_round_trip_with_nulls_for_missing_factors() {
        let row = |trial: u64, factor: &str, reason: Option<&str>| Row {
            trial,
            mode: "off".into(),
            family: "gap".into(),
            outcome: if reason.is_some() { Outcome::Failed } else { Outcome::Crossed },
            reason: reason.map(String::from),
            factors: [(factor.to_string(), trial as f64 / 10.0)].into_iter().collect(),
            duration: 10.0,
            simulated: 10.0,
            progress_m: 3.0,
            course_length: 2.3,
            speed_mean: 0.5,
            roll_max_deg: 1.0,
            pitch_max_deg: 2.0,
            startup_s: 0.1,
            scene_s: 0.02,
            loop_step_us: 80.0,
            physics_step_us: 40.0,
            wall_s: 1.0,
            map_rmse_m: None,
            slip_mean_mm: None,
            slip_max_mm: None,
            heading_drift_deg: None,
        };
        let rows = vec![row(0, "gap.gap", None), row(1, "stairs.rise", Some("timed out"))];
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("rows.parquet");
        write(&p, &rows).unwrap();
        let r = SerializedFileReader::new(std::fs::File::open(&p).unwrap()).unwrap();
        assert_eq!(r.metadata().file_metadata().num_rows(), 2);
        let got: Vec<String> = r.get_row_iter(None).unwrap().map(|x| x.unwrap().to_string()).collect();
        assert!(got[0].contains("gap_gap: 0E0") && got[0].contains("stairs_rise: null") && got[0].contains("reason: null"), "{got:?}");
        assert!(got[1].contains("stairs_rise: 0.1") && got[1].contains("reason: \"timed out\"") && got[1].contains("outcome: \"failed\""), "{got:?}");
    }
}
