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
    // accepted (15 soundings in 9 files, 5 formats; Palu, the one true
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
    assert_eq!(prepared_count, 14);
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
    assert_eq!(from_format.levels.len(), 104);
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
    assert_eq!(from_format.levels.len(), 71);
    assert!((from_format.levels[0].height_m - 36.0).abs() < 1e-9);
    assert_eq!(from_format.levels[0].temperature_k, None);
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
