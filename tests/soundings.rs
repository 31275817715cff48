//! Real soundings through every format reader and the plausibility checks
//!: no real sounding is refused; every format gives the same
//! prepared environment as the same levels given as JSON; the §11
//! same-pressure merge on real reports; unit mix-ups are refused naming the
//! level and the rule.
//!
//! Data: `data/soundings/` (Tampa, Boise) and `tests/data/soundings/` (the
//! IEM six-station JSON, IGRA2 Utqiagvik, Wyoming CSV Norman 2023 and 1999,
//! Wyoming HTML Santarém and Norman 2018, Wyoming text Norman 2011, the
//! GEMPAK dump of Palu); provenance in the READMEs beside them. The
//! false-refusal measurement over every real sounding gathered from public
//! test fixtures (these and 126 more) is in `tests/data/soundings/README.md`.

use chango::engine::environment::{
    detect_format, parse_measured_json, parse_profile_text, MeasuredError, MeasuredProfile,
    ProfileFormat,
};
use chango::engine::models::case::EnvironmentCase;
use chango::engine::reference::MissionData;
use serde_json::{json, Value};

fn read(path: &str) -> String {
    std::fs::read_to_string(format!("{}/{path}", env!("CARGO_MANIFEST_DIR")))
        .unwrap_or_else(|e| panic!("{path}: {e}"))
}

const TAMPA: &str = "data/soundings/iem_raob_KTBW_1999050400Z.txt";
const BOISE: &str = "data/soundings/wyoming_BOI_72681_2010120912Z.txt";
const IEM: &str = "tests/data/soundings/iem_raob_19990504_00Z_six_stations.json";
const IGRA: &str = "tests/data/soundings/igra2_USM00070026-data_2010060100Z_3soundings.txt";
const CSV: &str = "tests/data/soundings/wyoming_csv_OUN_72357_2023052212Z.csv";
const HTML: &str = "tests/data/soundings/wyoming_html_SBSN_82244_2012010100Z.html";
const HTML_OUN: &str = "tests/data/soundings/wyoming_html_OUN_72357_2018122212Z.html";
const TEXT_OUN: &str = "tests/data/soundings/wyoming_text_OUN_72357_2011052212Z.txt";
const CSV_OUN_1999: &str = "tests/data/soundings/wyoming_csv_OUN_72357_1999050400Z.csv";
const GEMPAK_WAML: &str = "tests/data/soundings/gempak_WAML_97072_sigw_pres_unmrg.csv";

/// Every real sounding shipped: (name, file, pick).
fn every_real_sounding() -> Vec<(String, &'static str, Option<&'static str>)> {
    let mut out = vec![
        ("Tampa KTBW (whitespace)".to_string(), TAMPA, None),
        ("Boise BOI (TEXT:LIST)".to_string(), BOISE, None),
        ("Norman OUN (CSV)".to_string(), CSV, None),
        ("Santarem SBSN (HTML)".to_string(), HTML, None),
        (
            "Norman OUN 2018 (HTML, SHARPpy)".to_string(),
            HTML_OUN,
            None,
        ),
        (
            "Norman OUN 2011 (TEXT:LIST, MetPy)".to_string(),
            TEXT_OUN,
            None,
        ),
        (
            "Norman OUN 1999 (CSV, siphon)".to_string(),
            CSV_OUN_1999,
            None,
        ),
    ];
    for s in ["CYCB", "CYSA", "KBRO", "KCHS", "KJAN", "KTBW"] {
        out.push((format!("IEM {s}"), IEM, Some(s)));
    }
    for h in ["2010 06 01 00", "2010 06 01 12"] {
        out.push((format!("IGRA2 USM00070026 {h}"), IGRA, Some(h)));
    }
    // Issue 26: raw reports refused before (KREV: rows below the surface;
    // CYZS, KLKN: a surface offset) and the SPC format.
    for s in ["CYZS", "KLKN", "KREV"] {
        out.push((format!("IEM {s} (raw report)"), REFUSAL_CASES, Some(s)));
    }
    out.push((
        "Nashville BNA (SPC %RAW%, SHARPpy)".to_string(),
        SPC_BNA,
        None,
    ));
    out
}

/// The reference mission's environment on a profile (May, PMBT 70 F).
fn prepared(p: &MeasuredProfile) -> Result<EnvironmentCase, String> {
    MissionData::reference()
        .case_for_profile(5, p, Some(70.0), None)
        .map(|c| c.environment)
        .map_err(|e| e.to_string())
}

#[test]
fn no_real_sounding_is_refused() {
    // The false-refusal count over every real sounding shipped that is
    // accepted (19 soundings in 11 files, 6 formats; Palu, the one true
    // refusal, has its own test below); it must be zero. CYCB has a single
    // complete level, so it is a usable profile (it parses and passes every
    // plausibility check) but cannot be prepared (two complete levels are
    // needed); it is counted as parsed, not as prepared.
    let mut refused = Vec::new();
    let mut prepared_count = 0;
    for (name, file, pick) in every_real_sounding() {
        match parse_profile_text(&read(file), pick) {
            Ok(p) => {
                if p.complete_level_count() >= 2 {
                    prepared(&p).unwrap_or_else(|e| panic!("{name}: {e}"));
                    prepared_count += 1;
                }
            }
            Err(MeasuredError::TooFewCompleteLevels { found, .. }) if name == "IEM CYCB" => {
                assert_eq!(found, 1);
            }
            Err(e) => refused.push(format!("{name}: {e}")),
        }
    }
    assert!(refused.is_empty(), "false refusals: {refused:#?}");
    assert_eq!(prepared_count, 18);
}

#[test]
fn formats_are_detected_from_content() {
    assert_eq!(detect_format(&read(TAMPA)), ProfileFormat::SoundingText);
    assert_eq!(detect_format(&read(BOISE)), ProfileFormat::SoundingText);
    assert_eq!(detect_format(&read(IEM)), ProfileFormat::IemRaobJson);
    assert_eq!(detect_format(&read(IGRA)), ProfileFormat::Igra2);
    assert_eq!(detect_format(&read(CSV)), ProfileFormat::Csv);
    assert_eq!(detect_format(&read(HTML)), ProfileFormat::WyomingHtml);
    assert_eq!(detect_format(&read(HTML_OUN)), ProfileFormat::WyomingHtml);
    assert_eq!(detect_format(&read(TEXT_OUN)), ProfileFormat::SoundingText);
    assert_eq!(detect_format(&read(CSV_OUN_1999)), ProfileFormat::Csv);
    assert_eq!(
        detect_format(r#"{"levels": []}"#),
        ProfileFormat::JsonLevels
    );
}

#[test]
fn multi_sounding_documents_need_a_pick() {
    let e = parse_profile_text(&read(IEM), None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("6 stations") && e.contains("KJAN"), "{e}");
    let e = parse_profile_text(&read(IEM), Some("KXYZ"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("no station \"KXYZ\" in the IEM document"), "{e}");
    let e = parse_profile_text(&read(IGRA), None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("3 IGRA2 soundings") && e.contains("2010 06 01 12"),
        "{e}"
    );
}

/// The JSON level of one raw report in the source's own units (missing
/// pieces left out), or `None` when it has no height or nothing but one.
fn json_level(
    height: Option<f64>,
    pressure: Option<(&str, f64)>,
    temperature_c: Option<f64>,
    wind: Option<(&str, f64, f64)>,
) -> Option<Value> {
    let h = height?;
    if pressure.is_none() && temperature_c.is_none() && wind.is_none() {
        return None;
    }
    let mut l = json!({ "altitude_m": h });
    if let Some((field, p)) = pressure {
        l[field] = json!(p);
    }
    if let Some(t) = temperature_c {
        l["temperature_c"] = json!(t);
    }
    if let Some((field, s, d)) = wind {
        l[field] = json!(s);
        l["wind_direction_deg"] = json!(d);
    }
    Some(l)
}

fn from_json_levels(levels: Vec<Value>) -> MeasuredProfile {
    parse_measured_json(&json!({ "height_kind": "geopotential", "levels": levels }).to_string())
        .unwrap()
}

/// Every number of two prepared environments agrees within 1e-9 (each
/// value is the same conversion of the same printed number, so they agree
/// to round-off; 1e-9 in the unit of each value leaves a wide margin).
fn assert_same_environment(a: &EnvironmentCase, b: &EnvironmentCase, what: &str) {
    let pairs: [(&str, &Vec<f64>, &Vec<f64>); 7] = [
        (
            "atmosphere.altitude_m",
            &a.atmosphere.altitude_m,
            &b.atmosphere.altitude_m,
        ),
        (
            "atmosphere.pressure_pa",
            &a.atmosphere.pressure_pa,
            &b.atmosphere.pressure_pa,
        ),
        (
            "atmosphere.density_kg_m3",
            &a.atmosphere.density_kg_m3,
            &b.atmosphere.density_kg_m3,
        ),
        (
            "atmosphere.temperature_k",
            &a.atmosphere.temperature_k,
            &b.atmosphere.temperature_k,
        ),
        ("wind.altitude_m", &a.wind.altitude_m, &b.wind.altitude_m),
        ("wind.north_m_s", &a.wind.north_m_s, &b.wind.north_m_s),
        ("wind.east_m_s", &a.wind.east_m_s, &b.wind.east_m_s),
    ];
    for (name, x, y) in pairs {
        assert_eq!(x.len(), y.len(), "{what}: {name} lengths");
        for (i, (u, v)) in x.iter().zip(y).enumerate() {
            assert!((u - v).abs() <= 1e-9, "{what}: {name}[{i}] {u} vs {v}");
        }
    }
}

fn nan_free(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

#[test]
fn iem_json_equals_the_same_levels_as_json() {
    // Independent reading: the document with NaN made null, KTBW's rows
    // with a height, the 9999.9 hPa sentinel dropped, in height order.
    let doc: Value = serde_json::from_str(&read(IEM).replace("NaN", "null")).unwrap();
    for station in ["KTBW", "KJAN", "CYSA"] {
        let rows = doc["profiles"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["station"] == station)
            .unwrap()["profile"]
            .as_array()
            .unwrap()
            .clone();
        let mut levels: Vec<Value> = rows
            .iter()
            .filter_map(|r| {
                let p = r["pres"].as_f64().filter(|p| *p < 9999.0);
                let w = match (r["sknt"].as_f64(), r["drct"].as_f64()) {
                    (Some(s), Some(d)) => Some(("wind_speed_kt", s, d)),
                    _ => None,
                };
                json_level(
                    r["hght"].as_f64(),
                    p.map(|p| ("pressure_hpa", p)),
                    r["tmpc"].as_f64(),
                    w,
                )
            })
            .collect();
        levels.sort_by(|a, b| {
            a["altitude_m"]
                .as_f64()
                .unwrap()
                .total_cmp(&b["altitude_m"].as_f64().unwrap())
        });
        let from_format = parse_profile_text(&read(IEM), Some(station)).unwrap();
        let from_json = from_json_levels(levels);
        assert_same_environment(
            &prepared(&from_format).unwrap(),
            &prepared(&from_json).unwrap(),
            station,
        );
    }
    // KJAN's first row is the sentinel at 16 459 m; it is a wind level
    // placed by its height.
    let kjan = parse_profile_text(&read(IEM), Some("KJAN")).unwrap();
    assert_eq!(kjan.provenance["pressure_sentinel_levels"], json!([0]));
    assert_eq!(kjan.provenance["sorted_by_height"], json!(true));
}

/// Independent reading of a Wyoming TEXT:LIST table (text or the saved
/// HTML page): the data rows after the second rule line, up to `</PRE>` or
/// the end, by Wyoming's fixed 7-wide columns (PRES, HGHT, TEMP, DWPT,
/// RELH, MIXR, DRCT, SKNT, ...), as JSON levels.
fn wyoming_rows_as_json(page: &str) -> Vec<Value> {
    let mut levels = Vec::new();
    let mut in_table = false;
    let mut rules = 0;
    for line in page.lines() {
        if line.starts_with("------") {
            rules += 1;
            in_table = rules == 2;
            continue;
        }
        if !in_table || line.starts_with("</PRE>") {
            if line.starts_with("</PRE>") {
                in_table = false;
            }
            continue;
        }
        let col = |k: usize| {
            line.get(7 * k..7 * k + 7)
                .and_then(|s| s.trim().parse::<f64>().ok())
        };
        let w = match (col(7), col(6)) {
            (Some(s), Some(d)) => Some(("wind_speed_kt", s, d)),
            _ => None,
        };
        if let Some(l) = json_level(col(1), col(0).map(|p| ("pressure_hpa", p)), col(2), w) {
            levels.push(l);
        }
    }
    levels
}

#[test]
fn wyoming_html_equals_the_same_levels_as_json() {
    let page = read(HTML);
    let levels = wyoming_rows_as_json(&page);
    assert_eq!(levels.len(), 68, "69 rows, the first without a height");
    let from_format = parse_profile_text(&page, None).unwrap();
    // Line 10 of the page (the surface row) has no height.
    assert_eq!(from_format.provenance["lines_without_height"], json!([10]));
    assert_eq!(
        from_format.provenance["title"],
        "82244  Santarem Observations at 00Z 01 Jan 2012"
    );
    assert_same_environment(
        &prepared(&from_format).unwrap(),
        &prepared(&from_json_levels(levels)).unwrap(),
        "SBSN",
    );
}

#[test]
fn wyoming_html_with_its_station_block_equals_the_same_levels_as_json() {
    // Norman 2018-12-22 12Z as SHARPpy ships it: the page with its station
    // block, a 128 kt jet near 11 km, and two reports at 44.0 hPa (21 336 m,
    // the 70 000 ft wind report, and 21 330 m) that §11 merges.
    let page = read(HTML_OUN);
    let levels = wyoming_rows_as_json(&page);
    assert_eq!(levels.len(), 105, "105 rows, every one with a height");
    let from_format = parse_profile_text(&page, None).unwrap();
    // 105 rows, the 44.0 hPa pair merged, and the 1000 hPa row (a height
    // only, below the 345 m surface) dropped (issue 26).
    assert_eq!(from_format.levels.len(), 103);
    assert_eq!(
        from_format.provenance["dropped_below_surface"]
            .as_array()
            .map(Vec::len),
        Some(1)
    );
    assert_eq!(
        from_format.provenance["same_pressure_merged"],
        json!([{"kept": 73, "folded": 72}])
    );
    assert_eq!(from_format.provenance["station"]["identifier"], "OUN");
    assert_eq!(
        from_format.provenance["station"]["elevation_m"],
        json!(345.0)
    );
    assert_same_environment(
        &prepared(&from_format).unwrap(),
        &prepared(&from_json_levels(levels)).unwrap(),
        "OUN 2018 HTML",
    );
}

#[test]
fn wyoming_text_equals_the_same_levels_as_json() {
    // Norman 2011-05-22 12Z as MetPy ships it: the title line, no station
    // block, and the 1000 hPa row below the ground (36 m, the surface being
    // 966 hPa at 345 m) with a height only.
    let text = read(TEXT_OUN);
    let levels = wyoming_rows_as_json(&text);
    assert_eq!(levels.len(), 71);
    let from_format = parse_profile_text(&text, None).unwrap();
    // The 36 m row is dropped (issue 26): the profile starts at the surface.
    assert_eq!(from_format.levels.len(), 70);
    assert_eq!(
        from_format.provenance["dropped_below_surface"][0]["height_m"],
        json!(36.0)
    );
    assert!((from_format.levels[0].height_m - 345.0).abs() < 1e-9);
    assert!(from_format.levels[0].temperature_k.is_some());
    assert_same_environment(
        &prepared(&from_format).unwrap(),
        &prepared(&from_json_levels(levels)).unwrap(),
        "OUN 2011 text",
    );
}

#[test]
fn igra2_equals_the_same_levels_as_json() {
    // Independent reading: the 12Z sounding's lines (after its header,
    // before the next) by IGRA2's documented columns.
    let text = read(IGRA);
    let lines: Vec<&str> = text.lines().collect();
    let start = lines
        .iter()
        .position(|l| l.starts_with("#USM00070026 2010 06 01 12"))
        .unwrap();
    let mut levels = Vec::new();
    for l in lines[start + 1..]
        .iter()
        .take_while(|l| !l.starts_with('#'))
    {
        let f = |a: usize, b: usize| {
            let v: i64 = l[a - 1..b].trim().parse().unwrap();
            (v != -9999 && v != -8888).then_some(v as f64)
        };
        let w = match (f(47, 51), f(41, 45)) {
            (Some(s), Some(d)) => Some(("wind_speed_m_s", s / 10.0, d)),
            _ => None,
        };
        if let Some(j) = json_level(
            f(17, 21),
            f(10, 15).map(|p| ("pressure_pa", p)),
            f(23, 27).map(|t| t / 10.0),
            w,
        ) {
            levels.push(j);
        }
    }
    // IGRA2 lists the wind-only height levels (type 3x) after the pressure
    // levels: height order.
    levels.sort_by(|a, b| {
        a["altitude_m"]
            .as_f64()
            .unwrap()
            .total_cmp(&b["altitude_m"].as_f64().unwrap())
    });
    let from_format = parse_profile_text(&text, Some("2010 06 01 12")).unwrap();
    assert_same_environment(
        &prepared(&from_format).unwrap(),
        &prepared(&from_json_levels(levels)).unwrap(),
        "IGRA2 12Z",
    );
}

#[test]
fn csv_equals_the_same_levels_as_json() {
    // Norman 2023 and 1999 (the 3 May 1999 tornado outbreak's evening
    // sounding, ending at 251 hPa with its wind fields blank), both in the
    // Wyoming TEXT:CSV layout.
    for (file, rows) in [(CSV, None), (CSV_OUN_1999, Some(31))] {
        let text = read(file);
        let mut levels = Vec::new();
        for line in text.lines().skip(1) {
            let v: Vec<Option<f64>> = line
                .split(',')
                .map(|s| s.trim().parse::<f64>().ok().and_then(nan_free))
                .collect();
            // pressure_hPa 3, geopotential height_m 4, temperature_C 5,
            // wind direction_degree 11, wind speed_m/s 12.
            let w = match (v[12], v[11]) {
                (Some(s), Some(d)) => Some(("wind_speed_m_s", s, d)),
                _ => None,
            };
            if let Some(j) = json_level(v[4], v[3].map(|p| ("pressure_hpa", p)), v[5], w) {
                levels.push(j);
            }
        }
        if let Some(n) = rows {
            assert_eq!(levels.len(), n, "{file}");
        }
        let from_format = parse_profile_text(&text, None).unwrap();
        assert_same_environment(
            &prepared(&from_format).unwrap(),
            &prepared(&from_json_levels(levels)).unwrap(),
            file,
        );
    }
}

/// MetPy's GEMPAK dump of Palu (WAML, WMO 97072) with its header given the
/// GEMPAK units (PRES hPa, TEMP and DWPT °C, DRCT deg, SPED m/s, HGHT
/// geopotential m) and the -9999 sentinel made an empty (missing) field,
/// the data rows from `skip` on.
fn waml_csv(skip: usize) -> String {
    let text = read(GEMPAK_WAML);
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("PRES,TEMP,DWPT,DRCT,SPED,HGHT"));
    let mut out = vec!["pressure_hPa,temperature_C,dew point temperature_C,\
         wind direction_degree,wind speed_m/s,geopotential height_m"
        .to_string()];
    for line in lines.skip(skip) {
        let fields: Vec<&str> = line
            .split(',')
            .map(|f| if f == "-9999.0" { "" } else { f })
            .collect();
        out.push(fields.join(","));
    }
    out.join("\n")
}

#[test]
fn a_real_sounding_with_a_wrong_station_elevation_is_refused() {
    // The one real sounding gathered that chango refuses, rightly: Palu's
    // surface report (1004 hPa, 28.0 °C) sits at the station table's 6 m,
    // while its 1000 hPa level (26.2 °C) is at 120 m. Hydrostatically the
    // surface is at 120 - (R T_mean / g0) ln(1004/1000) = 85 m (other
    // station lists give about 79 m), so the 1003 hPa level MetPy placed at
    // 34.53 m, in ln p between the two, is 28.53 m above the surface where
    // 1 hPa is 8.76 m thick.
    let scale = |t1_c: f64, t2_c: f64| 287.05287 * (0.5 * (t1_c + t2_c) + 273.15) / 9.80665;
    let surface_m = 120.0 - scale(28.0, 26.2) * (1004.0_f64 / 1000.0).ln();
    assert!((surface_m - 85.0).abs() < 1.0, "{surface_m}");
    let e = parse_profile_text(&waml_csv(0), None)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("line 3 (levels[1]) height_m: at 34.53 m: hydrostatic consistency"),
        "{e}"
    );
    // The thickness printed (6 significant digits) is the hand value.
    let thickness = scale(28.0, 26.2) * (1004.0_f64 / 1003.0).ln();
    let printed: f64 = e
        .split("ln(p1/p2) is ")
        .nth(1)
        .and_then(|r| r.split(" m").next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{e}"));
    assert!(
        (printed - thickness).abs() < 1e-4,
        "{printed} vs {thickness}"
    );
    // Without the surface row and the level interpolated from it, the
    // rest (1000 hPa to 29 hPa) is accepted and prepared.
    let rest = parse_profile_text(&waml_csv(2), None).unwrap();
    assert!((rest.levels[0].height_m - 120.0).abs() < 1e-9);
    prepared(&rest).unwrap();
}

#[test]
fn csv_unit_words_are_honoured_or_refused_by_name() {
    let text = read(CSV);
    // Feet honoured: the same heights written in ft give the same profile.
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .replace("geopotential height_m", "geopotential height_ft");
    let mut ft = vec![header];
    for line in lines {
        let mut f: Vec<String> = line.split(',').map(str::to_string).collect();
        if let Ok(h) = f[4].trim().parse::<f64>() {
            f[4] = format!("{}", h / 0.3048);
        }
        ft.push(f.join(","));
    }
    let a = parse_profile_text(&text, None).unwrap();
    let b = parse_profile_text(&ft.join("\n"), None).unwrap();
    assert_eq!(a.levels.len(), b.levels.len());
    for (x, y) in a.levels.iter().zip(&b.levels) {
        // x / 0.3048 * 0.3048 round-trips to a few ulps of ~30 km.
        assert!((x.height_m - y.height_m).abs() < 1e-9);
    }
    for (from, to, named) in [
        ("pressure_hPa", "pressure_inHg", "'inHg'"),
        ("temperature_C", "temperature_R", "'R'"),
        ("wind speed_m/s", "wind speed_mph", "'mph'"),
        (
            "geopotential height_m",
            "geopotential height_furlong",
            "'furlong'",
        ),
        ("temperature_C", "temperature", "states no unit"),
    ] {
        let e = parse_profile_text(&text.replacen(from, to, 1), None)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("line 1:") && e.contains(named),
            "{from} -> {to}: {e}"
        );
    }
}

#[test]
fn boise_duplicates_merge_as_section_11_says() {
    // Lines 76-77: 115.0 hPa at 15240 m (50 000 ft, the wind report) and
    // at 15237 m; one level at 15237 m with every quantity.
    let p = parse_profile_text(&read(BOISE), None).unwrap();
    let at = p
        .levels
        .iter()
        .find(|l| l.pressure_pa == Some(11_500.0))
        .unwrap();
    assert!((at.height_m - 15_237.0).abs() < 1e-9);
    assert!(at.is_complete());
    assert_eq!(
        p.levels
            .iter()
            .filter(|l| l.pressure_pa == Some(11_500.0))
            .count(),
        1
    );
}

#[test]
fn ktlh_same_pressure_reports_merge_keeping_the_hypsometric_height() {
    // KTLH 1999-05-04 00Z, as the launch-day input work reported it: two reports at 6.0 hPa, a wind-only
    // level at 34 697 m and a complete one at 34 638 m, above a complete
    // level (values of the same sounding's kind; the 6.0 hPa pair as
    // reported). The merge keeps one level at the complete report's
    // height, so h_top is 34 638 m, not the 34 182 m of the level below
    // (the old duplicate rule dropped the complete report: -456 m).
    let body = json!({ "levels": [
        { "altitude_m": 30_000.0, "pressure_hpa": 11.6, "temperature_c": -45.0,
          "wind_speed_kt": 20.0, "wind_direction_deg": 90.0 },
        { "altitude_m": 34_182.0, "pressure_hpa": 6.5, "temperature_c": -38.0,
          "wind_speed_kt": 15.0, "wind_direction_deg": 100.0 },
        { "altitude_m": 34_697.0, "pressure_hpa": 6.0,
          "wind_speed_kt": 14.0, "wind_direction_deg": 105.0 },
        { "altitude_m": 34_638.0, "pressure_hpa": 6.0, "temperature_c": -37.5,
          "wind_speed_kt": 13.0, "wind_direction_deg": 110.0 } ] });
    let p = parse_measured_json(&body.to_string()).unwrap();
    assert_eq!(p.levels.len(), 3);
    assert!((p.levels[2].height_m - 34_638.0).abs() < 1e-9);
    assert_eq!(
        p.provenance["same_pressure_merged"],
        json!([{"kept": 3, "folded": 2}])
    );
    let env = prepared(&p).unwrap();
    let prov = env.provenance.unwrap();
    // h_top is ellipsoidal: z = R_p H / (R_p - H) + N_g; compare the
    // geometric part within 1 m of the hand value 34 638 + 34 638^2 / R_p.
    let h_top = prov["h_top_m"].as_f64().unwrap();
    let n_g = prov["geoid_undulation_m"].as_f64().unwrap_or(0.0);
    let z = 34_638.0 + 34_638.0_f64.powi(2) / (6_356_766.0 - 34_638.0);
    assert!(
        (h_top - n_g - z).abs() < 1.0,
        "h_top {h_top}, N_g {n_g}, z {z}"
    );
}

/// The Tampa levels as the JSON body with every altitude, pressure,
/// temperature or speed edited by `edit`.
fn tampa_json(edit: impl Fn(&mut serde_json::Map<String, Value>)) -> String {
    tampa_json_below(f64::INFINITY, edit)
}

/// As [`tampa_json`], the levels below `max_m` only.
fn tampa_json_below(max_m: f64, edit: impl Fn(&mut serde_json::Map<String, Value>)) -> String {
    let mut levels = Vec::new();
    for line in read(TAMPA).lines() {
        if line.trim_start().starts_with('#') || line.trim().is_empty() {
            continue;
        }
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|x| x.parse().unwrap_or(f64::NAN))
            .collect();
        if v.iter().take(6).any(|x| !x.is_finite()) || v[1] >= max_m {
            continue;
        }
        let mut l = json!({ "altitude_m": v[1], "pressure_hpa": v[0], "temperature_c": v[2],
                             "wind_speed_kt": v[5], "wind_direction_deg": v[4] });
        edit(l.as_object_mut().unwrap());
        levels.push(l);
    }
    json!({ "levels": levels }).to_string()
}

/// An edit of one JSON level.
type Edit = Box<dyn Fn(&mut serde_json::Map<String, Value>)>;

fn scale(m: &mut serde_json::Map<String, Value>, field: &str, f: f64) {
    let v = m[field].as_f64().unwrap();
    m.insert(field.into(), json!(v * f));
}

#[test]
fn unit_mix_ups_are_refused_naming_the_level_and_rule() {
    assert!(parse_measured_json(&tampa_json(|_| {})).is_ok());
    let cases: Vec<(&str, Edit, &str, &str)> = vec![
        (
            "altitudes in km",
            Box::new(|m| scale(m, "altitude_m", 1e-3)),
            "altitude_m",
            "hydrostatic",
        ),
        (
            "altitudes in ft",
            Box::new(|m| scale(m, "altitude_m", 1.0 / 0.3048)),
            "altitude_m",
            "hydrostatic",
        ),
        (
            "kelvin as °C",
            Box::new(|m| {
                let t = m["temperature_c"].as_f64().unwrap();
                m.insert("temperature_c".into(), json!(t + 273.15));
            }),
            "temperature_c",
            "temperature envelope",
        ),
        (
            "pressures in Pa as hPa",
            Box::new(|m| scale(m, "pressure_hpa", 100.0)),
            "pressure_hpa",
            "pressure envelope",
        ),
        (
            "pressures in kPa as hPa",
            Box::new(|m| scale(m, "pressure_hpa", 0.1)),
            "pressure_hpa",
            "pressure envelope",
        ),
        (
            "speeds in m/s as kt",
            Box::new(|m| scale(m, "wind_speed_kt", 3600.0 / 1852.0 * 3.0)),
            "wind_speed_kt",
            "",
        ),
    ];
    for (what, edit, field, rule) in cases {
        // Below 30 km, so that heights in ft stay under the 100 km cap.
        let e = parse_measured_json(&tampa_json_below(30_000.0, edit)).unwrap_err();
        let s = e.to_string();
        assert!(s.starts_with("levels["), "{what}: {s}");
        assert!(s.contains(&format!("].{field}: ")), "{what}: {s}");
        assert!(s.contains(rule), "{what}: {s}");
    }
    // One level at 1e6 °C: the envelope, at that level, in °C.
    let e = parse_measured_json(&tampa_json(|m| {
        if m["altitude_m"] == json!(1513.0) {
            m.insert("temperature_c".into(), json!(1e6));
        }
    }))
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("].temperature_c: at 1513 m: temperature envelope: 1e6 °C"),
        "{e}"
    );
}

#[test]
fn a_density_off_p_over_rt_is_refused() {
    let body = tampa_json(|m| {
        if m["altitude_m"] == json!(122.0) {
            m.insert("density_kg_m3".into(), json!(1e6));
        }
    });
    let e = parse_measured_json(&body).unwrap_err().to_string();
    assert!(
        e.contains("].density_kg_m3: at 122 m: density 1e6 kg/m^3 disagrees"),
        "{e}"
    );
}

#[test]
fn errors_in_feet_stay_in_feet() {
    // The same levels with altitude_ft: accepted; one spoilt level is
    // named at its height in ft.
    let to_ft = |m: &mut serde_json::Map<String, Value>| {
        let h = m.remove("altitude_m").unwrap().as_f64().unwrap();
        m.insert("altitude_ft".into(), json!(h / 0.3048));
    };
    assert!(parse_measured_json(&tampa_json(to_ft)).is_ok());
    let e = parse_measured_json(&tampa_json(|m| {
        let h = m["altitude_m"].as_f64().unwrap();
        to_ft(m);
        if (h - 1513.0).abs() < 1e-9 {
            m.insert("altitude_ft".into(), json!(1513.0));
        }
    }))
    .unwrap_err()
    .to_string();
    assert!(e.contains("].altitude_ft: ") && e.contains(" ft"), "{e}");
    assert!(!e.contains(" m "), "{e}");
}

// ---------------------------------------------------------------------
// Issue 26: real reports refused falsely, and the refusals that stay.
// ---------------------------------------------------------------------

const REFUSAL_CASES: &str = "tests/data/soundings/iem_raob_19990504_00Z_refusal_cases.json";
const SPC_BNA: &str = "tests/data/soundings/spc_raw_BNA_723270_2014072800Z.txt";

fn warnings_of(p: &MeasuredProfile) -> Vec<(String, String)> {
    chango::engine::environment::warnings::profile_warnings(p)
        .into_iter()
        .map(|w| (w.code, w.message))
        .collect()
}

#[test]
fn krev_rows_below_the_surface_are_dropped_with_a_warning() {
    // KREV 1999-05-04 00Z: 1000, 925 and 850 hPa with heights only (31,
    // 693, 1401 m) below the 1516 m surface (838.3 hPa, 9.4 °C). Measured
    // from the 31 m row, the afternoon superadiabatic layer just above the
    // surface fell outside the near-ground layer and was refused
    // ("levels[5].temperature_k ... superadiabatic"); measured from the
    // surface it is inside it.
    let p = parse_profile_text(&read(REFUSAL_CASES), Some("KREV")).unwrap();
    assert!((p.levels[0].height_m - 1516.0).abs() < 1e-9);
    let dropped = p.provenance["dropped_below_surface"].as_array().unwrap();
    let heights: Vec<f64> = dropped
        .iter()
        .map(|d| d["height_m"].as_f64().unwrap())
        .collect();
    assert_eq!(heights, vec![31.0, 693.0, 1401.0]);
    let w = warnings_of(&p);
    let below = w
        .iter()
        .find(|(c, _)| c == "dropped_below_surface")
        .unwrap_or_else(|| panic!("{w:?}"));
    for name in [
        "levels[0] at 31 m",
        "levels[1] at 693 m",
        "levels[2] at 1401 m",
        "at 1516 m",
    ] {
        assert!(below.1.contains(name), "{}", below.1);
    }
    prepared(&p).unwrap();
}

#[test]
fn a_surface_offset_is_not_a_refusal() {
    // CYZS: 1002 hPa at 57 m under 1000 hPa at 83 m, -3.5 and -3.7 °C:
    // the hypsometric thickness is (R T_mean / g0) ln(1002/1000) = 15.8 m,
    // the heights differ by 26 m: 10.2 m, 1.3 hPa-equivalent (7.9 m per
    // hPa). KLKN: 827 hPa at 1608 m under 819.9 hPa at 1662 m. Both
    // within two 1 hPa sensor errors (the floor, 16.65 m); accepted.
    let scale = |t_c: f64| 287.05287 * (t_c + 273.15) / 9.80665;
    let cyzs = scale(-3.6) * (1002.0_f64 / 1000.0).ln();
    assert!((26.0 - cyzs - 10.2).abs() < 0.1, "{cyzs}");
    for s in ["CYZS", "KLKN"] {
        let p = parse_profile_text(&read(REFUSAL_CASES), Some(s))
            .unwrap_or_else(|e| panic!("{s}: {e}"));
        prepared(&p).unwrap_or_else(|e| panic!("{s}: {e}"));
    }
}

#[test]
fn ksic_names_the_cold_250_hpa_temperature_first() {
    // KSIC: -84.3 °C at 250 hPa in a tropical sounding. The layers on
    // either side of it fail the hypsometric check, and the cooling into
    // it is superadiabatic; its temperature is in every failure, so it is
    // named first, and every failure is listed.
    let e = parse_profile_text(&read(REFUSAL_CASES), Some("KSIC"))
        .unwrap_err()
        .to_string();
    let first = e.lines().next().unwrap();
    assert!(first.contains("temperature_k"), "{e}");
    assert!(e.contains("likely cause: the temperature of"), "{e}");
    assert!(e.contains("(-84.3 °C)"), "{e}");
    assert!(
        e.lines().filter(|l| l.starts_with("  - ")).count() >= 1,
        "{e}"
    );
}

#[test]
fn ksya_names_the_45_k_per_km_cooling_first() {
    // KSYA: 45.6 K/km of cooling near 500 hPa; the refusal starts with it,
    // not with a marginal mismatch at the surface.
    let e = parse_profile_text(&read(REFUSAL_CASES), Some("KSYA"))
        .unwrap_err()
        .to_string();
    let first = e.lines().next().unwrap();
    assert!(
        first.contains("temperature_k") && first.contains("lapse rate"),
        "{e}"
    );
}

/// Geometric height of a geopotential height (docs/MODEL.md §11).
fn geometric(h_gp: f64) -> f64 {
    6_356_766.0 * h_gp / (6_356_766.0 - h_gp)
}

/// JSON levels of the standard atmosphere at geopotential heights
/// `heights` (USSA-76 p and T at each, so every layer is hydrostatic), with
/// a wind of `wind_kt(i)` from 270 deg.
fn standard_levels(heights: &[f64], wind_kt: impl Fn(usize) -> f64) -> Vec<Value> {
    heights
        .iter()
        .enumerate()
        .map(|(i, &h)| {
            let air = chango::engine::data::ussa76::ussa76(geometric(h)).unwrap();
            json!({ "altitude_m": h, "pressure_pa": air.pressure_pa,
                    "temperature_k": air.temperature_k,
                    "wind_speed_kt": wind_kt(i), "wind_direction_deg": 270.0 })
        })
        .collect()
}

fn levels_body(levels: Vec<Value>) -> String {
    json!({ "height_kind": "geopotential", "levels": levels }).to_string()
}

#[test]
fn a_1413_m_height_blunder_in_one_level_is_refused_naming_it() {
    let heights: Vec<f64> = (0..11).map(|k| k as f64 * 2000.0).collect();
    let good = standard_levels(&heights, |_| 10.0);
    assert!(parse_measured_json(&levels_body(good.clone())).is_ok());
    let mut bad = good;
    bad[5]["altitude_m"] = json!(10_000.0 + 1413.0);
    let e = parse_measured_json(&levels_body(bad))
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("levels[5].altitude_m: at 11413 m: hydrostatic consistency"),
        "{e}"
    );
    assert!(
        e.contains("likely cause: the height of levels[5] at 11413 m"),
        "{e}"
    );
}

#[test]
fn pressures_rising_with_height_are_refused() {
    let heights: Vec<f64> = (0..6).map(|k| k as f64 * 2000.0).collect();
    let mut levels = standard_levels(&heights, |_| 10.0);
    levels[3]["pressure_pa"] = json!(levels[2]["pressure_pa"].as_f64().unwrap() + 100.0);
    let e = parse_measured_json(&levels_body(levels))
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("levels[3].pressure_pa: pressure must not increase with height"),
        "{e}"
    );
}

#[test]
fn a_100_kt_spike_between_10_kt_neighbours_is_refused() {
    // 300 m apart: the shear limit is 0.1 1/s x 300 m + 5 m/s = 35 m/s;
    // 100 kt against 10 kt is 46.3 m/s.
    let heights: Vec<f64> = (0..8).map(|k| 1000.0 + k as f64 * 300.0).collect();
    let levels = standard_levels(&heights, |i| if i == 4 { 100.0 } else { 10.0 });
    let e = parse_measured_json(&levels_body(levels))
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("levels[4].wind_speed_kt: at 2200 m: wind shear") || e.contains("wind shear"),
        "{e}"
    );
    assert!(e.contains("likely cause: the wind of levels[4]"), "{e}");
}

/// Three standard-atmosphere levels 2 hPa apart near 900 hPa above a
/// consistent surface, the middle layer's top moved up by `extra_m`.
fn thin_layer_body(extra_m: f64) -> String {
    // Geopotential heights of 904, 902, 900 and 898 hPa in USSA-76 found
    // by bisection on the standard's pressure.
    let height_of = |p_pa: f64| {
        let (mut lo, mut hi) = (0.0_f64, 3000.0_f64);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            let p = chango::engine::data::ussa76::ussa76(geometric(mid))
                .unwrap()
                .pressure_pa;
            if p > p_pa {
                lo = mid
            } else {
                hi = mid
            }
        }
        0.5 * (lo + hi)
    };
    let heights: Vec<f64> = [90_400.0, 90_200.0, 90_000.0, 89_800.0]
        .iter()
        .map(|&p| height_of(p))
        .collect();
    let mut levels = standard_levels(&heights, |_| 10.0);
    for (l, p) in levels.iter_mut().zip([904.0, 902.0, 900.0, 898.0]) {
        l.as_object_mut().unwrap().remove("pressure_pa");
        l["pressure_hpa"] = json!(p);
    }
    for l in &mut levels[2..] {
        let h = l["altitude_m"].as_f64().unwrap();
        l["altitude_m"] = json!(h + extra_m);
    }
    levels_body(levels)
}

#[test]
fn the_thin_layer_floor_holds_at_its_edge() {
    // The floor: two independent 1 hPa pressure errors at sea level in the
    // standard atmosphere, 2 (R T0 / g0)(100 Pa / 101325 Pa) = 16.65 m
    // (docs/MODEL.md §11). Across 2 hPa near 900 hPa the other terms give
    // 5 % of 17.8 m plus the whole-hPa rounding (R T / g0)(50/90200 +
    // 50/90000) = 8.9 m plus 1 m: 10.8 m, below it. So a layer 16.5 m off
    // passes and one 16.8 m off is refused (the bisection heights carry
    // about 1e-9 m; the T-mean approximation of the hypsometric equation
    // 1e-4 m over 18 m).
    let floor: f64 = 2.0 * 287.05287 * 288.15 / 9.80665 * 100.0 / 101_325.0;
    assert!((floor - 16.65).abs() < 0.01, "{floor}");
    assert!(parse_measured_json(&thin_layer_body(floor - 0.15)).is_ok());
    let e = parse_measured_json(&thin_layer_body(floor + 0.15))
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("levels[2].altitude_m:") && e.contains("tolerance 16.6"),
        "{e}"
    );
}

#[test]
fn whole_hpa_printing_widens_the_tolerance_aloft() {
    // 33 and 29 hPa, printed whole: each may be off by 0.5 hPa, so the
    // layer's allowance is (R T / g0)(50/3300 + 50/2900) beyond 5 %; the
    // same pressures printed with a decimal (33.0 reads as 33) are not
    // distinguishable, so the test compares whole hPa with Pa to one
    // decimal (3300.0 Pa -> 0 decimals of Pa: the coding rounding,
    // 0.05 hPa). A departure between the two allowances passes only
    // printed in whole hPa.
    let t = 220.0;
    let scale = 287.05287 * t / 9.80665;
    let hyp = scale * (33.0_f64 / 29.0).ln();
    let rel = 0.05 * hyp + 1.0;
    let whole = rel + scale * (50.0 / 3300.0 + 50.0 / 2900.0);
    let tenth = rel + scale * (5.0 / 3300.0 + 5.0 / 2900.0);
    assert!(tenth > 16.65, "{tenth}");
    let off = 0.5 * (whole + tenth);
    let body = |p1: Value, p2: Value, field: &str| {
        let h1 = 24_000.0;
        let mk = |h: f64, p: Value| {
            let mut l = json!({ "altitude_m": h, "temperature_k": t,
                                "wind_speed_kt": 10.0, "wind_direction_deg": 270.0 });
            l[field] = p;
            l
        };
        // A surface-like level below, consistent with the first (so the
        // inconsistent layer is not a surface row).
        let p0 = if field == "pressure_hpa" {
            json!(35)
        } else {
            json!(3500)
        };
        let h0 = h1 - scale * (35.0_f64 / 33.0).ln();
        levels_body(vec![mk(h0, p0), mk(h1, p1), mk(h1 + hyp + off, p2)])
    };
    assert!(parse_measured_json(&body(json!(33), json!(29), "pressure_hpa")).is_ok());
    let e = parse_measured_json(&body(json!(3300), json!(2900), "pressure_pa")).unwrap_err();
    assert!(e.to_string().contains("hydrostatic consistency"), "{e}");
}

#[test]
fn a_lone_inconsistent_surface_row_is_dropped_two_are_refused() {
    // A standard profile whose surface row sits 30 m too low (3.6 hPa-
    // equivalent): dropped with a warning naming it, the rest accepted.
    let heights: Vec<f64> = (0..8).map(|k| 100.0 + k as f64 * 500.0).collect();
    let mut levels = standard_levels(&heights, |_| 10.0);
    // 80 m too low: the layer's tolerance is 5 % of 500 m plus the coding
    // rounding (R T / g0)(2 x 50 Pa / 1000 hPa) = 8 m plus 1 m, 34 m.
    levels[0]["altitude_m"] = json!(20.0);
    let p = parse_measured_json(&levels_body(levels.clone())).unwrap();
    assert_eq!(p.levels.len(), 7);
    assert_eq!(p.provenance["dropped_surface_row"]["index"], 0);
    let w = warnings_of(&p);
    assert!(
        w.iter()
            .any(|(c, m)| c == "dropped_surface_row" && m.contains("levels[0] at 20 m")),
        "{w:?}"
    );
    // A second inconsistent row higher up: refused, both listed.
    levels[4]["altitude_m"] = json!(heights[4] + 400.0);
    let e = parse_measured_json(&levels_body(levels))
        .unwrap_err()
        .to_string();
    assert!(e.contains("hydrostatic consistency"), "{e}");
    assert!(e.contains("at 20 m") && e.contains("at 2500 m"), "{e}");
}

#[test]
fn half_a_wind_is_a_level_without_a_wind() {
    // An IEM row with a direction and no speed: read as no wind, warned.
    let text = read(TAMPA);
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let k = lines
        .iter()
        .position(|l| l.trim_start().starts_with("500.0 "))
        .unwrap();
    let mut f: Vec<String> = lines[k].split_whitespace().map(str::to_string).collect();
    f[5] = "NaN".into();
    lines[k] = f.join(" ");
    let p = parse_profile_text(&lines.join("\n"), None).unwrap();
    let w = warnings_of(&p);
    assert!(
        w.iter()
            .any(|(c, m)| c == "half_missing_wind" && m.contains(&format!("{}", k + 1))),
        "{w:?}"
    );
    let at = p
        .levels
        .iter()
        .find(|l| l.pressure_pa == Some(50_000.0))
        .unwrap();
    assert!(!at.has_wind());
}

#[test]
fn a_row_printed_twice_is_merged_with_a_warning() {
    // The IEM cassette prints some wind-only rows twice (same height and
    // values): one level, a warning.
    let heights: Vec<f64> = (0..5).map(|k| 100.0 + k as f64 * 500.0).collect();
    let mut levels = standard_levels(&heights, |_| 10.0);
    let wind_only =
        json!({ "altitude_m": 1400.0, "wind_speed_kt": 12.0, "wind_direction_deg": 260.0 });
    levels.insert(3, wind_only.clone());
    levels.insert(3, wind_only);
    let p = parse_measured_json(&levels_body(levels)).unwrap();
    assert_eq!(p.levels.len(), 6);
    let w = warnings_of(&p);
    assert!(
        w.iter().any(|(c, m)| c == "duplicate_rows_merged"
            && m.contains("levels[4] at 1400 m repeats levels[3] at 1400 m")),
        "{w:?}"
    );
}

#[test]
fn the_spc_raw_format_reads_sharppys_bna_example() {
    // SHARPpy's examples/data/14072800.BNA: Nashville 2014-07-28 00Z. Its
    // first row (1000 hPa at 82 m, everything else -9999) lies below the
    // 989 hPa surface at 210 m and is dropped with a warning.
    let text = read(SPC_BNA);
    assert_eq!(detect_format(&text), ProfileFormat::SpcRaw);
    let p = parse_profile_text(&text, None).unwrap();
    assert_eq!(p.provenance["station"], "BNA");
    assert_eq!(p.provenance["observation_time"], "140728/0000");
    assert_eq!(chango::engine::environment::release_month(&p), Some(7));
    assert!((p.levels[0].height_m - 210.0).abs() < 1e-9);
    assert_eq!(p.levels[0].pressure_pa, Some(98_900.0));
    // 87 data rows (lines 6-92), one dropped.
    assert_eq!(p.levels.len(), 86, "{}", p.provenance);
    // 10 kt from 265 deg: toward 85 deg, 5.144 m/s.
    let (n, e) = (
        p.levels[0].wind_north_m_s.unwrap(),
        p.levels[0].wind_east_m_s.unwrap(),
    );
    assert!((n.hypot(e) - 10.0 * 1852.0 / 3600.0).abs() < 1e-9);
    assert!(e > 0.0);
    prepared(&p).unwrap();
}

/// The false-refusal run over a corpus of real soundings (issue 26), not a
/// test: `CHANGO_SOUNDING_CORPUS=DIR cargo test --test soundings -- --ignored
/// corpus --nocapture` reads every file in DIR (an IEM document with several
/// stations: each station), and prints each refusal and the counts.
#[test]
#[ignore = "a measurement over files not in the repository"]
fn corpus_false_refusal_run() {
    let Ok(dir) = std::env::var("CHANGO_SOUNDING_CORPUS") else {
        panic!("set CHANGO_SOUNDING_CORPUS to a directory of soundings");
    };
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    let (mut tried, mut ok, mut incomplete) = (0, 0, 0);
    let mut refused = Vec::new();
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        let picks: Vec<Option<String>> = if detect_format(&text) == ProfileFormat::IemRaobJson {
            let doc: Value = serde_json::from_str(&text.replace("NaN", "null")).unwrap();
            doc["profiles"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| p["station"].as_str().map(str::to_string))
                .collect()
        } else {
            vec![None]
        };
        for pick in picks {
            tried += 1;
            let name = format!("{} {}", f.display(), pick.clone().unwrap_or_default());
            match parse_profile_text(&text, pick.as_deref()) {
                Ok(p) if p.complete_level_count() >= 2 => match prepared(&p) {
                    Ok(_) => ok += 1,
                    Err(e) => refused.push(format!("{name}: prepare: {e}")),
                },
                Ok(_) | Err(MeasuredError::TooFewCompleteLevels { .. }) => incomplete += 1,
                Err(e) => refused.push(format!("{name}: {e}")),
            }
        }
    }
    for r in &refused {
        eprintln!("REFUSED {r}\n");
    }
    eprintln!(
        "corpus: {tried} soundings, {ok} accepted and prepared, {incomplete} with fewer than two \
         complete levels, {} refused",
        refused.len()
    );
}
