//! The trace CSV contract and atomic writes.

use sim::{trace_header, write_bytes_atomic, write_json_atomic, write_trace_csv, TraceRow};

type Res = Result<(), Box<dyn std::error::Error>>;

fn scratch(name: &str) -> Result<std::path::PathBuf, std::io::Error> {
    let d = std::env::temp_dir().join(format!("sim-files-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d)?;
    Ok(d)
}

#[test]
fn header_is_the_spec_header() {
    let mut expected =
        String::from("t,x1,x2,x3,x4,xr1,xr2,xr3,xr4,e1,e2,e3,e4,rho1,rho2,rho3,rho4,u1,u2,theta");
    for i in 1..=23 {
        expected.push_str(&format!(",w{i}"));
    }
    expected.push_str(",buffer_stored,buffer_rank,sigma_min");
    assert_eq!(trace_header(4, 2, 23), expected);
}

fn row(t: f64, theta: Option<f64>) -> TraceRow {
    TraceRow {
        t,
        x: vec![0.1, 0.2],
        xr: vec![0.0, 0.25],
        e: vec![0.1, -0.05],
        rho: vec![1.0, 1.0],
        u: vec![3.5],
        theta,
        w: vec![1.0, -2.0, 0.125],
        buffer_stored: 3,
        buffer_rank: 2,
        sigma_min: 1e-3,
    }
}

#[test]
fn rows_are_written_exactly_and_atomically() -> Res {
    let d = scratch("csv")?;
    let path = d.join("trace.csv");
    write_trace_csv(&path, &[row(0.0, Some(0.5)), row(0.01, None)])?;
    let text = std::fs::read_to_string(&path)?;
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], trace_header(2, 1, 3));
    assert_eq!(
        lines[1],
        "0,0.1,0.2,0,0.25,0.1,-0.05,1,1,3.5,0.5,1,-2,0.125,3,2,0.001"
    );
    assert_eq!(
        lines[2],
        "0.01,0.1,0.2,0,0.25,0.1,-0.05,1,1,3.5,,1,-2,0.125,3,2,0.001"
    );
    // No temporary file left behind.
    let names: Vec<String> = std::fs::read_dir(&d)?
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
        .collect();
    assert_eq!(names, vec!["trace.csv".to_string()]);
    // Rows of different sizes or with NaN are refused and the old file is untouched.
    let mut bad = row(0.02, None);
    bad.x[0] = f64::NAN;
    assert!(write_trace_csv(&path, &[row(0.0, None), bad]).is_err());
    let mut short = row(0.02, None);
    short.w.pop();
    assert!(matches!(
        write_trace_csv(&path, &[row(0.0, None), short]),
        Err(sim::Error::DimensionMismatch { .. })
    ));
    assert_eq!(std::fs::read_to_string(&path)?, text);
    std::fs::remove_dir_all(&d)?;
    Ok(())
}

#[test]
fn json_and_bytes_are_written_atomically() -> Res {
    let d = scratch("json")?;
    let path = d.join("m.json");
    write_json_atomic(&path, &serde_json::json!({"a": 1, "b": [1.5]}))?;
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path)?)?;
    assert_eq!(v["b"][0], 1.5);
    write_bytes_atomic(d.join("x.bin"), b"abc")?;
    assert_eq!(std::fs::read(d.join("x.bin"))?, b"abc");
    // A missing directory is an Io error naming the file.
    let e = write_bytes_atomic(d.join("no/such/dir.txt"), b"x").err();
    assert!(matches!(e, Some(sim::Error::Io { ref path, .. }) if path.contains("dir.txt")));
    std::fs::remove_dir_all(&d)?;
    Ok(())
}
