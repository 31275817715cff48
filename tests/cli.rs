//! The command line end to end: the binary is run as a user would.

use std::path::PathBuf;
use std::process::Command;

fn chango() -> Command {
    Command::new(env!("CARGO_BIN_EXE_chango"))
}

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("chango-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn simulate_prints_events_and_separation_as_json() {
    let out = chango()
        .args(["simulate", "--month", "3", "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let names: Vec<&str> = v["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["event"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "liftoff",
            "pitchover_start",
            "ramp_start",
            "gravity_turn_start",
            "srb_separation"
        ]
    );
    assert!(v["separation"]["altitude_rate_m_s"].as_f64().unwrap() > 0.0);
}

/// `chango case` prints the exact case `chango design` runs: designing that
/// file gives the same Chi Table bytes (any design is reproducible from one file).
#[test]
fn case_file_reproduces_the_design() {
    let dir = tempdir("repro");
    let a = dir.join("a");
    let st = chango()
        .args(["design", "--month", "8", "--pmbt", "77.5", "-o"])
        .arg(&a)
        .status()
        .unwrap();
    assert!(st.success());
    let case = chango()
        .args(["case", "--month", "8", "--pmbt", "77.5"])
        .output()
        .unwrap();
    assert!(case.status.success());
    let case_path = dir.join("case.json");
    std::fs::write(&case_path, &case.stdout).unwrap();
    let b = dir.join("b");
    let st = chango()
        .arg("design")
        .arg(&case_path)
        .arg("-o")
        .arg(&b)
        .status()
        .unwrap();
    assert!(st.success());
    let csv_a = std::fs::read(a.join("chi_table.csv")).unwrap();
    let csv_b = std::fs::read(b.join("chi_table.csv")).unwrap();
    assert_eq!(csv_a, csv_b);
    // A second design into a directory that holds one is refused, naming
    // --force, and leaves the files as they were; with --force it overwrites.
    let again = chango()
        .arg("design")
        .arg(&case_path)
        .arg("-o")
        .arg(&b)
        .output()
        .unwrap();
    assert!(!again.status.success());
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(
        err.contains("--force") && err.contains("already holds a design"),
        "{err}"
    );
    std::fs::write(b.join("chi_table.csv"), "marker").unwrap();
    let refused = chango()
        .arg("design")
        .arg(&case_path)
        .arg("-o")
        .arg(&b)
        .output()
        .unwrap();
    assert!(!refused.status.success());
    assert_eq!(std::fs::read(b.join("chi_table.csv")).unwrap(), b"marker");
    let forced = chango()
        .arg("design")
        .arg(&case_path)
        .args(["--force", "-o"])
        .arg(&b)
        .status()
        .unwrap();
    assert!(forced.success());
    assert_eq!(std::fs::read(b.join("chi_table.csv")).unwrap(), csv_a);
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("result.json")).unwrap()).unwrap();
    assert_eq!(r["converged"], true);
    assert_eq!(r["chi_table_sha256"].as_str().unwrap().len(), 64);
    // fly the CSV back under the case: the summary reports the separation state.
    let fly = chango()
        .arg("fly")
        .arg(&case_path)
        .arg(a.join("chi_table.csv"))
        .output()
        .unwrap();
    assert!(
        fly.status.success(),
        "{}",
        String::from_utf8_lossy(&fly.stderr)
    );
    assert!(String::from_utf8_lossy(&fly.stdout).contains("separation:"));
    // The table on the environment it was designed on is inside the
    // reference limits; with q·alpha_t limited to 1 Pa·deg it is not, and
    // the verdict names that indicator alone.
    assert!(
        String::from_utf8_lossy(&fly.stdout).contains("verdict: GO"),
        "{}",
        String::from_utf8_lossy(&fly.stdout)
    );
    let mut tight =
        serde_json::to_value(chango::engine::reference::MissionData::reference()).unwrap();
    tight["load_limits"]["q_alpha_total_pa_deg"]["limit"] = serde_json::json!(1.0);
    let tight_path = dir.join("tight.json");
    std::fs::write(&tight_path, tight.to_string()).unwrap();
    let fly = chango()
        .arg("fly")
        .arg(&case_path)
        .arg(a.join("chi_table.csv"))
        .arg("--limits-from")
        .arg(&tight_path)
        .output()
        .unwrap();
    assert!(fly.status.success());
    assert!(
        String::from_utf8_lossy(&fly.stdout)
            .contains("verdict: NO-GO (failed: q_alpha_total_pa_deg)\n"),
        "{}",
        String::from_utf8_lossy(&fly.stdout)
    );
    // adjust with a slip inside the reference table, as CSV.
    let adj = chango()
        .arg("adjust")
        .arg(a.join("result.json"))
        .args(["--slip-min", "30", "--month", "8", "--csv"])
        .output()
        .unwrap();
    assert!(
        adj.status.success(),
        "{}",
        String::from_utf8_lossy(&adj.stderr)
    );
    assert!(String::from_utf8_lossy(&adj.stdout).starts_with("delta_altitude_ft,roll_deg"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_case_is_refused_with_the_field_named() {
    let dir = tempdir("bad");
    let case = chango().args(["case", "--month", "1"]).output().unwrap();
    let mut v: serde_json::Value = serde_json::from_slice(&case.stdout).unwrap();
    v["mission"]["gravity_turn_start_s"] = serde_json::json!(5.0);
    let p = dir.join("bad.json");
    std::fs::write(&p, v.to_string()).unwrap();
    let out = chango().arg("simulate").arg(&p).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("mission.gravity_turn_start_s"), "{err}");
    // A slip outside the yaw-bias table is refused, naming the argument.
    let out = chango()
        .args(["adjust", "/nonexistent.csv", "--slip-min", "500"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sounding_design_records_its_provenance() {
    let dir = tempdir("sounding");
    let case = chango()
        .args([
            "case",
            "--month",
            "5",
            "--sounding",
            "data/soundings/iem_raob_KTBW_1999050400Z.txt",
        ])
        .output()
        .unwrap();
    assert!(
        case.status.success(),
        "{}",
        String::from_utf8_lossy(&case.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&case.stdout).unwrap();
    let prov = &v["environment"]["provenance"];
    assert!(prov["measured"]["file"]
        .as_str()
        .unwrap()
        .ends_with("iem_raob_KTBW_1999050400Z.txt"));
    assert!(prov["h_top_m"].as_f64().unwrap() > 30_000.0);
    let _ = std::fs::remove_dir_all(&dir);
}

fn run_ok(args: &[&str]) -> String {
    let out = chango().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "chango {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Count `<g class="series">` in an SVG file after parsing it as XML.
fn svg_series(path: &std::path::Path) -> usize {
    let text = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    doc.descendants()
        .filter(|n| n.attribute("class") == Some("series"))
        .count()
}

#[test]
fn plot_commands_write_svg_files() {
    let d = tempdir("plot");
    let s = |p: &str| d.join(p).display().to_string();
    run_ok(&["design", "--month", "1", "-o", &s("m1")]);
    run_ok(&["design", "--month", "7", "-o", &s("m7")]);
    run_ok(&[
        "plot",
        "table",
        &s("m1/result.json"),
        "--compare",
        &s("m7/chi_table.csv"),
        "-o",
        &s("table.svg"),
    ]);
    assert_eq!(svg_series(&d.join("table.svg")), 8);
    run_ok(&[
        "plot",
        "assessment",
        &s("m1/case.json"),
        &s("m1/result.json"),
        "--newer",
        &s("m7/case.json"),
        "-o",
        &s("assessment.svg"),
    ]);
    // Three panels (q·alpha_t, q·|beta|, alpha_t), two flights each, and
    // the verdict (the reference mission's limits) in the title.
    assert_eq!(svg_series(&d.join("assessment.svg")), 6);
    let a = std::fs::read_to_string(d.join("assessment.svg")).unwrap();
    assert!(
        a.contains(" — GO</text>") || a.contains(" — NO-GO</text>"),
        "the verdict in the title"
    );
    run_ok(&["plot", "winds", &s("m1/case.json"), "-o", &s("winds.svg")]);
    // Monthly mean and prepared (no sounding given), north and east.
    assert_eq!(svg_series(&d.join("winds.svg")), 4);
    let out = run_ok(&[
        "plot",
        "design-space",
        "--month",
        "1",
        "--grid",
        "5",
        "--threads",
        "1",
        "-o",
        &s("ds.svg"),
    ]);
    assert!(out.contains("grid 5x5") && out.contains(" s;"), "{out}");
    assert_eq!(svg_series(&d.join("ds.svg")), 1);
    let _ = std::fs::remove_dir_all(&d);
}

/// `chango montecarlo`: a small set writes one JSON line per case and a
/// summary that agrees with them, and says where, each path whole;
/// `--case i` re-runs line i exactly, and `--set DIR --case i` with the
/// set's own solver (Newton here, where the flags' default is Powell);
/// `--write-case` prints the outcome too; the written case files design
/// (Newton, from the initial guess) to the set's solution within the
/// solvers' agreement (1e-4 deg, 1e-5 deg/s).
#[test]
fn montecarlo_writes_cases_summary_and_reruns_a_case() {
    let d = tempdir("montecarlo");
    let s = |p: &str| d.join(p).display().to_string();
    let out = run_ok(&[
        "montecarlo",
        "--cases",
        "6",
        "--seed",
        "42",
        "--month",
        "2",
        "--solver",
        "newton",
        "--threads",
        "2",
        "-o",
        &s("set/"),
    ]);
    assert!(out.contains("converged: "), "{out}");
    let written: Vec<String> = [
        "cases.jsonl",
        "summary.json",
        "iterations.svg",
        "separation_errors.svg",
        "alpha_peaks.svg",
    ]
    .iter()
    .map(|f| s(&format!("set/{f}")))
    .collect();
    assert!(
        out.contains(&format!("wrote {}\n", written.join(", "))),
        "{out}"
    );
    assert!(out.contains("iterations histogram: "), "{out}");
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(d.join("set/cases.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 6);
    for (i, l) in lines.iter().enumerate() {
        assert_eq!(l["index"].as_u64(), Some(i as u64));
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("set/summary.json")).unwrap()).unwrap();
    let converged = lines
        .iter()
        .filter(|l| l["design"]["converged"] == true)
        .count();
    assert_eq!(summary["converged"].as_u64(), Some(converged as u64));
    assert_eq!(summary["recorded"].as_u64(), Some(6));
    assert_eq!(summary["spec"]["seed"].as_u64(), Some(42));
    let hist: u64 = summary["iteration_histogram"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["count"].as_u64().unwrap())
        .sum();
    assert_eq!(hist, 6);
    for svg in ["iterations.svg", "separation_errors.svg", "alpha_peaks.svg"] {
        assert!(svg_series(&d.join("set").join(svg)) >= 1, "{svg}");
    }

    let one = run_ok(&[
        "montecarlo",
        "--cases",
        "6",
        "--seed",
        "42",
        "--month",
        "2",
        "--solver",
        "newton",
        "--case",
        "3",
        "-o",
        &s("one"),
    ]);
    let json_end = one.rfind("}\nwall time").unwrap() + 1;
    let rerun: serde_json::Value = serde_json::from_str(&one[..json_end]).unwrap();
    assert_eq!(
        rerun, lines[3],
        "case 3 re-run alone differs from the set's line"
    );

    // The set's own case with its own solver: --set reads the spec from
    // the set's summary.json (no --solver given) and checks the re-run
    // against its cases.jsonl; --write-case prints the outcome too.
    let again = chango()
        .args([
            "montecarlo",
            "--set",
            &s("set"),
            "--case",
            "3",
            "--write-case",
            "-o",
            &s("one/"),
        ])
        .output()
        .unwrap();
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    let again_out = String::from_utf8_lossy(&again.stdout);
    let json_end = again_out.rfind("}\nwall time").unwrap() + 1;
    let rerun: serde_json::Value = serde_json::from_str(&again_out[..json_end]).unwrap();
    assert_eq!(rerun["design"]["solver"], "newton");
    assert_eq!(
        rerun, lines[3],
        "--set's case 3 differs from the set's line"
    );
    assert!(
        String::from_utf8_lossy(&again.stderr).contains("the same outcome as in"),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    assert!(
        again_out.contains(&format!(
            "wrote {}, {} (case 3 of seed 42)\n",
            s("one/design_case.json"),
            s("one/flight_case.json")
        )),
        "{again_out}"
    );
    // The flags without --solver name a Powell set: given the Newton set's
    // own directory, that is refused, naming --set.
    let err = chango()
        .args([
            "montecarlo",
            "--cases",
            "6",
            "--seed",
            "42",
            "--month",
            "2",
            "--case",
            "3",
            "-o",
            &s("set"),
        ])
        .output()
        .unwrap();
    assert!(!err.status.success());
    let err = String::from_utf8_lossy(&err.stderr);
    assert!(
        err.contains("solver newton") && err.contains("--set"),
        "{err}"
    );
    run_ok(&[
        "design",
        &s("one/design_case.json"),
        "--solver",
        "newton",
        "-o",
        &s("d3"),
    ]);
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("d3/result.json")).unwrap()).unwrap();
    let az = r["solution"]["launch_azimuth_deg"].as_f64().unwrap();
    let pr = r["solution"]["pitch_rate_deg_s"].as_f64().unwrap();
    let want_az = lines[3]["design"]["solution"]["launch_azimuth_deg"]
        .as_f64()
        .unwrap();
    let want_pr = lines[3]["design"]["solution"]["pitch_rate_deg_s"]
        .as_f64()
        .unwrap();
    assert!((az - want_az).abs() < 1e-4, "{az} vs {want_az}");
    assert!((pr - want_pr).abs() < 1e-5, "{pr} vs {want_pr}");

    // A bad flag value names the rule; nothing is written.
    let bad = chango()
        .args(["montecarlo", "--cases", "0", "-o", &s("bad")])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("cases"));
    assert!(!d.join("bad/cases.jsonl").exists());
    let _ = std::fs::remove_dir_all(&d);
}

/// `chango case --sounding` takes every real format (told from the
/// content), with `--pick` for multi-sounding files.
#[test]
fn case_takes_every_sounding_format() {
    for (file, pick, format) in [
        (
            "tests/data/soundings/wyoming_html_SBSN_82244_2012010100Z.html",
            None,
            "wyoming_text_list_html",
        ),
        (
            "tests/data/soundings/wyoming_csv_OUN_72357_2023052212Z.csv",
            None,
            "csv",
        ),
        (
            "tests/data/soundings/iem_raob_19990504_00Z_six_stations.json",
            Some("KJAN"),
            "iem_raob_json",
        ),
        (
            "tests/data/soundings/igra2_USM00070026-data_2010060100Z_3soundings.txt",
            Some("2010 06 01 12"),
            "igra2",
        ),
    ] {
        let mut args = vec!["case", "--month", "5", "--sounding", file];
        if let Some(p) = pick {
            args.extend(["--pick", p]);
        }
        let v: serde_json::Value = serde_json::from_str(&run_ok(&args)).unwrap();
        assert_eq!(
            v["environment"]["provenance"]["measured"]["detected_format"], format,
            "{file}"
        );
    }
}

/// A unit mix-up in a sounding file is refused naming the level and rule,
/// in the file's units, and nothing is written.
#[test]
fn case_refuses_a_sounding_in_the_wrong_units() {
    let dir = tempdir("units");
    // The Norman CSV with its metres labelled as feet: every height shrinks
    // by 0.3048, so the hypsometric thickness no longer matches.
    let text =
        std::fs::read_to_string("tests/data/soundings/wyoming_csv_OUN_72357_2023052212Z.csv")
            .unwrap()
            .replacen("geopotential height_m", "geopotential height_ft", 1);
    let file = dir.join("oun_ft.csv");
    std::fs::write(&file, text).unwrap();
    let out = chango()
        .args(["case", "--month", "5", "--sounding"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("hydrostatic consistency") && err.contains(" ft"),
        "{err}"
    );
    assert!(err.contains("line 3 (levels[1])"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The help of `chango` and of every subcommand under it, as the binary
/// prints it (`--help`), by walking each help's `Commands:` list.
fn every_help(path: &mut Vec<String>, out: &mut Vec<(String, String)>) {
    let help = run_ok(
        &path
            .iter()
            .map(String::as_str)
            .chain(["--help"])
            .collect::<Vec<_>>(),
    );
    let subcommands: Vec<String> = help
        .split_once("Commands:\n")
        .map(|(_, rest)| {
            rest.lines()
                .take_while(|l| l.starts_with("  "))
                .filter_map(|l| l.split_whitespace().next())
                .filter(|name| *name != "help")
                .map(str::to_string)
                .collect()
        })
        .unwrap_or_default();
    out.push((format!("chango {}", path.join(" ")), help));
    for s in subcommands {
        path.push(s);
        every_help(path, out);
        path.pop();
    }
}

/// No `--help` of the binary shows a backslash (clap printed rustdoc's
/// `\[deg F\]` escapes verbatim), each ends with examples, one at least
/// of its own command, and `chango --help` says what a Chi Table is.
#[test]
fn help_texts_have_no_backslash_and_end_with_examples() {
    let mut helps = Vec::new();
    every_help(&mut Vec::new(), &mut helps);
    let names: Vec<&str> = helps.iter().map(|(p, _)| p.trim()).collect();
    for want in [
        "chango design",
        "chango plot winds",
        "chango montecarlo",
        "chango serve",
    ] {
        assert!(names.contains(&want), "{want} not walked: {names:?}");
    }
    assert!(helps.len() >= 14, "{names:?}");
    for (path, help) in &helps {
        assert!(
            !help.contains('\\'),
            "`{} --help` shows a backslash:\n{help}",
            path.trim()
        );
    }
    for (path, help) in &helps {
        let path = path.trim();
        let (_, examples) = help
            .rsplit_once("\nExamples:\n")
            .unwrap_or_else(|| panic!("`{path} --help` ends with no example:\n{help}"));
        assert!(
            examples.lines().any(|l| l.trim().starts_with(path)),
            "`{path} --help` has no example of its own: {examples}"
        );
    }
    assert!(
        helps[0]
            .1
            .contains("\nA Chi Table is the roll, pitch, yaw and throttle"),
        "{}",
        helps[0].1
    );
}

/// The error of a failed run: not a success, nothing on stdout, and stderr.
fn run_err(args: &[&str]) -> String {
    let out = chango().args(args).output().unwrap();
    assert!(!out.status.success(), "chango {args:?} succeeded");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A January design in a fresh folder `name` (as `-o NAME/out/`, with the
/// slash), and the folder.
fn designed(name: &str) -> (PathBuf, String) {
    let d = tempdir(name);
    let out = run_ok(&[
        "design",
        "--month",
        "1",
        "-o",
        &format!("{}/out/", d.display()),
    ]);
    (d, out)
}

/// `design` says where it wrote, each path whole (not "out//result.json,
/// chi_table.csv, case.json").
#[test]
fn design_prints_every_path_whole() {
    let (d, out) = designed("paths");
    let s = |p: &str| d.join(p).display().to_string();
    assert!(
        out.contains(&format!(
            "wrote {}, {}, {}\n",
            s("out/result.json"),
            s("out/chi_table.csv"),
            s("out/case.json")
        )),
        "{out}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// A case file where a table is wanted: the error names the file, the
/// kinds a table comes in and the kind given (not serde's "invalid type:
/// map, expected a sequence").
#[test]
fn a_table_error_names_the_file_and_the_kinds() {
    let (d, _) = designed("kinds");
    let s = |p: &str| d.join(p).display().to_string();
    let err = run_err(&["plot", "table", &s("out/case.json")]);
    assert!(
        err.contains(&s("out/case.json"))
            && err.contains("expected a Chi Table: a design result (result.json)")
            && err.contains("got a case file"),
        "{err}"
    );
    assert!(!err.contains("invalid type"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

/// `fly RESULT CASE`, the wrong way round: the error says the order and
/// the command to run; `plot assessment` the same; the right order flies.
#[test]
fn swapped_case_and_table_say_the_order() {
    let (d, _) = designed("order");
    let s = |p: &str| d.join(p).display().to_string();
    for table in ["out/result.json", "out/chi_table.csv"] {
        let err = run_err(&["fly", &s(table), &s("out/case.json")]);
        assert!(
            err.contains("wrong way round")
                && err.contains("takes CASE.json first, then TABLE")
                && err.contains(&format!("chango fly {} {}", s("out/case.json"), s(table))),
            "{err}"
        );
    }
    let err = run_err(&[
        "plot",
        "assessment",
        &s("out/result.json"),
        &s("out/case.json"),
        "--newer",
        &s("out/case.json"),
    ]);
    assert!(err.contains("takes CASE.json first, then TABLE"), "{err}");
    run_ok(&["fly", &s("out/case.json"), &s("out/result.json")]);
    let _ = std::fs::remove_dir_all(&d);
}

/// Each error sentence once: `fly --engine-out-s 500` printed its three
/// times, `montecarlo --cases 0` twice.
#[test]
fn an_error_says_each_sentence_once() {
    let (d, _) = designed("once");
    let s = |p: &str| d.join(p).display().to_string();
    let err = run_err(&[
        "fly",
        &s("out/case.json"),
        &s("out/result.json"),
        "--engine-out-s",
        "500",
    ]);
    assert_eq!(err.lines().count(), 1, "{err}");
    let sentence = "engine_out_s: must lie after liftoff and before SRB separation";
    assert_eq!(err.matches(sentence).count(), 1, "{err}");
    let err = run_err(&["montecarlo", "--cases", "0", "-o", &s("mc0")]);
    assert_eq!(err.matches("cases: must be 1..=").count(), 1, "{err}");
    assert!(!d.join("mc0").exists());
    let _ = std::fs::remove_dir_all(&d);
}

/// A negative number after a numeric flag is its value (clap read `-200`
/// as a flag): the value reaches the case (or its own range check).
#[test]
fn negative_numbers_after_a_flag_are_its_value() {
    let out = chango()
        .args(["case", "--month", "1", "--pmbt", "-200"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("unexpected argument"), "{err}");
    if out.status.success() {
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["environment"]["pmbt_f"].as_f64(), Some(-200.0));
    } else {
        assert!(err.contains("pmbt"), "{err}");
    }
    let out = run_ok(&["simulate", "--month", "1", "--azimuth", "-0.5", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["launch_azimuth_deg"].as_f64(), Some(-0.5));
}

/// A README block the tests run: `<!-- readme-test: run -->` (every
/// command line must succeed) or `<!-- readme-test: output -->` (`$ `
/// lines are commands, the lines after each its stdout) on the line above
/// the fence.
struct ReadmeBlock {
    output: bool,
    /// Line index of the block's first line inside the fence.
    start: usize,
    /// Its lines.
    lines: Vec<String>,
}

const README_MARK: &str = "<!-- readme-test: ";

fn readme_blocks(text: &str) -> Vec<ReadmeBlock> {
    let lines: Vec<&str> = text.lines().collect();
    let mut blocks = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        if let Some(rest) = lines[i].strip_prefix(README_MARK) {
            let output = match rest.trim_end_matches(" -->") {
                "run" => false,
                "output" => true,
                other => panic!("README line {}: unknown readme-test {other:?}", i + 1),
            };
            assert!(
                lines[i + 1].starts_with("```"),
                "README line {}: no fence",
                i + 2
            );
            let start = i + 2;
            let end = start
                + lines[start..]
                    .iter()
                    .position(|l| l.starts_with("```"))
                    .unwrap();
            blocks.push(ReadmeBlock {
                output,
                start,
                lines: lines[start..end].iter().map(|l| l.to_string()).collect(),
            });
            i = end;
        }
        i += 1;
    }
    blocks
}

/// A line with its timing fields (wall times, which no two runs share)
/// cut: everything after "wall time: " and "flew the table twice in ".
fn without_times(line: &str) -> String {
    for mark in ["wall time: ", "flew the table twice in "] {
        if let Some(at) = line.find(mark) {
            return format!("{}…", &line[..at + mark.len()]);
        }
    }
    line.to_string()
}

/// Run `command` in the shell in `dir`, where `chango` and
/// `target/release/chango` are this build's binary and `data/` the
/// repository's; its stdout.
fn run_in_shell(dir: &std::path::Path, command: &str) -> String {
    let out = Command::new("sh")
        .arg("-c")
        .arg(format!("set -e; {command}"))
        .current_dir(dir)
        .env(
            "PATH",
            format!(
                "{}:{}",
                dir.join("bin").display(),
                std::env::var("PATH").unwrap_or_default()
            ),
        )
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "README command failed: {command}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The README's command-line walk-through runs as written, in order, in a
/// fresh folder (the quick start, then the Command line, Plots and Monte
/// Carlo sections' marked blocks), and its example outputs are this
/// binary's, timings aside. `CHANGO_UPDATE_README=1 cargo test --test cli
/// readme` rewrites the example outputs from the binary.
#[test]
fn readme_examples_run_as_written_and_show_the_binarys_output() {
    let readme_path = concat!(env!("CARGO_MANIFEST_DIR"), "/README.md");
    let readme = std::fs::read_to_string(readme_path).unwrap();
    let blocks = readme_blocks(&readme);
    assert!(blocks.iter().filter(|b| b.output).count() >= 2);
    assert!(blocks.iter().any(|b| !b.output));

    let dir = tempdir("readme");
    let bin = env!("CARGO_BIN_EXE_chango");
    std::fs::create_dir_all(dir.join("bin")).unwrap();
    std::fs::create_dir_all(dir.join("target/release")).unwrap();
    std::os::unix::fs::symlink(bin, dir.join("bin/chango")).unwrap();
    std::os::unix::fs::symlink(bin, dir.join("target/release/chango")).unwrap();
    std::os::unix::fs::symlink(
        concat!(env!("CARGO_MANIFEST_DIR"), "/data"),
        dir.join("data"),
    )
    .unwrap();

    let update = std::env::var_os("CHANGO_UPDATE_README").is_some();
    let mut new_lines: Vec<String> = readme.lines().map(str::to_string).collect();
    // Blocks rewritten last first, so that earlier line numbers hold.
    let mut rewrites: Vec<(usize, usize, Vec<String>)> = Vec::new();
    let mut ran = 0;
    for b in &blocks {
        if !b.output {
            for line in &b.lines {
                let command = line.split(" # ").next().unwrap().trim();
                // The build and the service are not the command line's:
                // the service's walk-through has its own test.
                if command.is_empty()
                    || command.starts_with("cargo ")
                    || command.split_whitespace().nth(1) == Some("serve")
                {
                    continue;
                }
                run_in_shell(&dir, command);
                ran += 1;
            }
            continue;
        }
        let mut generated = Vec::new();
        let mut i = 0;
        while i < b.lines.len() {
            let command = b.lines[i]
                .strip_prefix("$ ")
                .unwrap_or_else(|| panic!("README line {}: not a `$ ` command", b.start + i + 1));
            let want_end = b.lines[i + 1..]
                .iter()
                .position(|l| l.starts_with("$ "))
                .map_or(b.lines.len(), |p| i + 1 + p);
            let want: Vec<String> = b.lines[i + 1..want_end]
                .iter()
                .map(|l| without_times(l))
                .collect();
            let got_text = run_in_shell(&dir, command);
            ran += 1;
            let got: Vec<String> = got_text.lines().map(without_times).collect();
            if !update {
                assert_eq!(
                    got.join("\n"),
                    want.join("\n"),
                    "README line {}: `{command}` prints otherwise (CHANGO_UPDATE_README=1 cargo test --test cli readme regenerates)",
                    b.start + i + 1
                );
            }
            generated.push(b.lines[i].clone());
            generated.extend(got_text.lines().map(str::to_string));
            i = want_end;
        }
        rewrites.push((b.start, b.start + b.lines.len(), generated));
    }
    assert!(ran >= 6, "{ran} README commands ran");
    if update {
        for (start, end, lines) in rewrites.into_iter().rev() {
            new_lines.splice(start..end, lines);
        }
        std::fs::write(readme_path, new_lines.join("\n") + "\n").unwrap();
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn manifest(path: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(path)
}

/// Issue 26: the CLI checks the PMBT with the service's function and
/// message (`pmbt_f: must be within 0..120 deg F (got 300)`).
#[test]
fn design_refuses_a_pmbt_the_service_refuses() {
    let out = chango().args(["case", "--pmbt", "300"]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("pmbt_f: must be within 0..120 deg F (got 300)"),
        "{err}"
    );
}

/// Issue 26: a sounding is prepared on its release month's mean unless
/// --month says otherwise (which warns). Tampa's IEM file is from May.
#[test]
fn month_defaults_to_the_soundings_release_month() {
    let tampa = manifest("tests/data/soundings/iem_raob_19990504_00Z_six_stations.json");
    let out = chango()
        .args(["case", "--pick", "KTBW", "--sounding"])
        .arg(&tampa)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("month: 5, the sounding's release month"),
        "{err}"
    );
    let case: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(case["environment"]["provenance"]["month"], 5);
    let out = chango()
        .args(["case", "--month", "1", "--pick", "KTBW", "--sounding"])
        .arg(&tampa)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("warning (month): --month 1, but the sounding was released in month 5"),
        "{err}"
    );
}

/// Issue 26: `plot winds --sounding` draws only the sounding the case was
/// prepared from, unless --force, naming the SHA-256 expected.
#[test]
fn plot_winds_refuses_another_sounding() {
    let dir = tempdir("winds");
    let boise = manifest("data/soundings/wyoming_BOI_72681_2010120912Z.txt");
    let bna = manifest("tests/data/soundings/spc_raw_BNA_723270_2014072800Z.txt");
    let out = chango()
        .args(["case", "--sounding"])
        .arg(&boise)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let case_path = dir.join("case.json");
    std::fs::write(&case_path, &out.stdout).unwrap();
    let case: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let expected = case["environment"]["provenance"]["measured"]["sha256"]
        .as_str()
        .unwrap()
        .to_string();
    let svg = dir.join("w.svg");
    let run = |sounding: &PathBuf, force: bool| {
        let mut c = chango();
        c.args(["plot", "winds"])
            .arg(&case_path)
            .arg("--sounding")
            .arg(sounding);
        if force {
            c.arg("--force");
        }
        c.arg("-o").arg(&svg).output().unwrap()
    };
    assert!(run(&boise, false).status.success());
    let other = run(&bna, false);
    assert!(!other.status.success());
    let err = String::from_utf8_lossy(&other.stderr);
    assert!(err.contains(&expected) && err.contains("--force"), "{err}");
    assert!(run(&bna, true).status.success());
}
