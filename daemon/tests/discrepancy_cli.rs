//! `leg discrepancy` end to end: a simulated session with a hidden effect must come out with that
//! effect named, fitted near its simulated size and the held-out gap shrunk; a clean session must
//! come out with nothing added; bad input must fail with a message naming the problem.

use std::path::Path;
use std::process::{Command, Output};
use std::time::Instant;

fn leg() -> Command {
    Command::new(env!("CARGO_BIN_EXE_leg"))
}

/// Simulate `seconds` of the default experiment with `rig` (None: the default rig) into `out`.
fn sim(rig: Option<&Path>, seconds: &str, seed: &str, out: &Path) {
    let mut c = leg();
    c.arg("sim");
    if let Some(r) = rig {
        c.arg("--rig").arg(r);
    }
    let st = c
        .args(["--seconds", seconds, "--seed", seed, "-o"])
        .arg(out)
        .status()
        .expect("run leg sim");
    assert!(st.success(), "leg sim failed");
}

fn discrepancy(session: &Path, extra: &[&str], json: &Path, report: Option<&Path>) -> Output {
    let mut c = leg();
    c.arg("discrepancy")
        .arg(session)
        .args(extra)
        .arg("--json")
        .arg(json);
    if let Some(r) = report {
        c.arg("--report").arg(r);
    }
    let start = Instant::now();
    let out = c.output().expect("run leg discrepancy");
    eprintln!(
        "leg discrepancy {} took {:.1} s",
        session.display(),
        start.elapsed().as_secs_f64()
    );
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).expect("json file")).expect("valid JSON")
}

#[test]
fn hidden_cogging_is_named_fitted_and_closes_the_gap() {
    let dir = tempfile::tempdir().expect("tempdir");
    let base = include_str!("../../configs/rig.toml");
    let off = "[effects.cogging]\nenabled = false";
    assert!(
        base.contains(off),
        "configs/rig.toml changed its cogging section"
    );
    let rig = dir.path().join("cogging.toml");
    std::fs::write(&rig, base.replace(off, "[effects.cogging]\nenabled = true")).expect("write");
    let mcap = dir.path().join("s.mcap");
    sim(Some(&rig), "30", "3", &mcap);
    let json = dir.path().join("out.json");
    let html = dir.path().join("out.html");
    let out = discrepancy(&mcap, &["--split", "0.6"], &json, Some(&html));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("Iteration 1"), "{stdout}");
    assert!(stdout.contains("cogging"), "{stdout}");

    let v = read_json(&json);
    assert_eq!(v["schema"], "leg-discrepancy/1");
    assert_eq!(v["validation_source"]["kind"], "split");
    let first = &v["iterations"][0]["verdict"];
    assert_eq!(first["kind"], "effect", "{first}");
    assert_eq!(first["effect"], "cogging", "{first}");
    let e0 = &v["effects"][0];
    assert_eq!(e0["effect"], "cogging");
    let param = |name: &str| {
        e0["parameters"]
            .as_array()
            .expect("parameters")
            .iter()
            .find(|p| p["name"] == name)
            .and_then(|p| p["value"].as_f64())
            .unwrap_or_else(|| panic!("no {name} in {e0}"))
    };
    let amplitude = param("cogging_sin_nm").hypot(param("cogging_cos_nm"));
    assert!(
        (amplitude - 0.03).abs() < 0.2 * 0.03,
        "cogging amplitude {amplitude} N·m, simulated 0.03"
    );
    let reduction = v["gaps"]["gap"]["reduction_percent"]
        .as_f64()
        .expect("reduction");
    assert!(reduction > 50.0, "gap reduction {reduction} %");

    let page = std::fs::read_to_string(&html).expect("html report");
    assert!(page.contains("<svg"));
    assert!(page.contains("cogging"));
    assert!(!page.contains("<script"), "the report must not run scripts");
    assert!(!page.contains("http://") && !page.contains("https://"));
}

#[test]
fn clean_session_adds_nothing() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mcap = dir.path().join("clean.mcap");
    sim(None, "30", "3", &mcap);
    let json = dir.path().join("out.json");
    discrepancy(&mcap, &["--split", "0.6", "--no-diagnostics"], &json, None);
    let v = read_json(&json);
    assert_eq!(
        v["final_verdict"]["kind"], "no_significant_missing_effect",
        "{}",
        v["final_verdict"]
    );
    assert_eq!(v["effects"].as_array().map(Vec::len), Some(0));
    assert!(v["diagnostics"].is_null());
}

#[test]
fn bad_input_is_rejected_with_a_clear_message() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("short.csv");
    sim(None, "2", "1", &csv);
    let run = |args: &[&std::ffi::OsStr]| {
        let out = leg()
            .arg("discrepancy")
            .args(args)
            .output()
            .expect("run leg discrepancy");
        assert!(!out.status.success(), "{args:?} should fail");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let err = run(&[csv.as_os_str(), "--split".as_ref(), "1.5".as_ref()]);
    assert!(err.contains("--split"), "{err}");

    // Checked before the session is read: the session named here does not exist.
    let missing = dir.path().join("nope.mcap");
    for bad in ["fast", "0", "-40", "inf"] {
        let arg = format!("--knee-cutoff={bad}");
        let err = run(&[missing.as_os_str(), arg.as_ref()]);
        assert!(err.contains("--knee-cutoff"), "{bad}: {err}");
        assert!(
            !err.contains("nope.mcap"),
            "{bad}: read before checked: {err}"
        );
    }

    let err = run(&[missing.as_os_str()]);
    assert!(err.contains(&missing.display().to_string()), "{err}");

    // 2 s split 70/30 leaves less than the minimum on both sides.
    let err = run(&[csv.as_os_str()]);
    assert!(err.contains("identification data is too short"), "{err}");
}

/// A leg of other parameters than the default rig (25–40 % away), simulated by MuJoCo
/// (tests/python/mujoco_leg_session.py) with the Coulomb law −F_c·tanh(q̇/`vs`) and written as the
/// interchange CSV `csv`.
fn other_leg_csv(vs: f64, seconds: f64, seed: u64, csv: &Path) -> leg_estimator::RigConfig {
    let mut rig = leg_estimator::RigConfig::default();
    let l = &mut rig.leg;
    l.m1_kg *= 1.3;
    l.m2_kg *= 0.75;
    l.i1_kg_m2 *= 1.35;
    l.i2_kg_m2 *= 0.7;
    l.lc1_m *= 0.8;
    l.lc2_m *= 1.25;
    l.viscous_pivot_nm_s_rad *= 1.4;
    l.viscous_knee_nm_s_rad *= 0.65;
    l.coulomb_pivot_nm *= 0.7;
    l.coulomb_knee_nm *= 1.35;
    rig.simulation.coulomb_smoothing_rad_s = vs;
    let rows = leg_tests::mujoco_leg_session(&rig, seconds, seed, serde_json::json!({}));
    let f = std::fs::File::create(csv).expect("csv");
    leg_estimator::interchange::write_csv(std::io::BufWriter::new(f), &rows).expect("write csv");
    rig
}

/// On a session of weak, slow excitation (six tones of 0.1–0.6 Hz, 0.5 N·m in all) the leg hardly
/// accelerates and the knee torque is nearly the gravity torque. A knee "spring" of about the
/// gravity stiffness then fits the knee rows far better than the baseline, by driving β4 and β5
/// towards zero. No leg of the rig's masses and lengths has such β, so the spring is not physical and
/// nothing is named. (The session is clean, and what is left is still reported as an unexplained
/// residual: weak excitation is a known limit, docs/discrepancy.md "Weak excitation".)
#[test]
fn on_a_weakly_excited_session_no_effect_is_named_that_contradicts_the_rigs_masses() {
    let dir = tempfile::tempdir().unwrap();
    let mut rig = leg_estimator::RigConfig::default();
    let l = &mut rig.leg;
    for (v, k) in [
        (&mut l.m1_kg, 0.68),
        (&mut l.m2_kg, 1.22),
        (&mut l.i1_kg_m2, 0.62),
        (&mut l.i2_kg_m2, 1.38),
        (&mut l.lc1_m, 1.28),
        (&mut l.lc2_m, 0.77),
        (&mut l.viscous_pivot_nm_s_rad, 1.35),
        (&mut l.viscous_knee_nm_s_rad, 0.72),
        (&mut l.coulomb_pivot_nm, 0.66),
        (&mut l.coulomb_knee_nm, 1.3),
        (&mut l.l1_m, 0.9),
        (&mut l.l2_m, 1.15),
    ] {
        *v *= k;
    }
    rig.sensors.imu.distance_m = 0.16;
    rig.simulation.coulomb_smoothing_rad_s = 0.002;
    let tones = [
        (0.1, 0.3),
        (0.2, 1.9),
        (0.3, 4.0),
        (0.4, 2.2),
        (0.5, 5.1),
        (0.6, 0.7),
    ];
    let tau: Vec<f64> = (0..60_000)
        .map(|k| {
            let t = k as f64 / 1000.0;
            let x: f64 = tones
                .iter()
                .map(|(f, ph)| (std::f64::consts::TAU * f * t + ph).sin())
                .sum::<f64>()
                * 0.5
                / 6.0;
            let ramp = t.min(60.0 - t).clamp(0.0, 1.0);
            x * (0.5 - 0.5 * (std::f64::consts::PI * ramp).cos())
        })
        .collect();
    let rows = leg_tests::mujoco_leg_session(&rig, 60.0, 1, serde_json::json!({ "tau": tau }));
    let csv = dir.path().join("slow.csv");
    let f = std::fs::File::create(&csv).expect("csv");
    leg_estimator::interchange::write_csv(std::io::BufWriter::new(f), &rows).expect("write csv");
    let rig_file = sparse_rig(dir.path(), "slow.rig.toml", &rig, 0.1);
    let json = dir.path().join("slow.json");
    let rig_arg = rig_file.to_str().unwrap();
    let out = discrepancy(&csv, &["--rig", rig_arg, "--no-diagnostics"], &json, None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r = read_json(&json);
    assert_eq!(
        r["settings"]["rig_check"]["m2_kg"].as_f64(),
        Some(rig.leg.m2_kg),
        "the report says which masses were checked"
    );
    assert_eq!(
        r["effects"].as_array().map(Vec::len),
        Some(0),
        "an effect was named on a clean session: {}",
        r["effects"]
    );
    // The check acted: the spring fitted far above its threshold and was turned down because its
    // model contradicts the rig.
    let spring = r["iterations"][0]["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["effect"] == "knee_spring")
        .expect("the spring is scored");
    assert!(
        spring["delta_bic"].as_f64().unwrap() > 100.0 * spring["threshold"].as_f64().unwrap(),
        "the spring no longer fits far above its threshold: {spring}"
    );
    assert!(
        spring["plausibility_note"]
            .as_str()
            .is_some_and(|n| n.contains("contradicts the rig")),
        "the spring was not turned down by the rig: {spring}"
    );
    assert_eq!(spring["plausible"], false, "{spring}");
}

/// A rig file as a lab would write it for that leg: geometry, masses, IMU distance, g — and a
/// simulated-bench setting `simulation.coulomb_smoothing_rad_s` the analysis must not depend on.
fn sparse_rig(
    dir: &Path,
    name: &str,
    rig: &leg_estimator::RigConfig,
    bench_vs: f64,
) -> std::path::PathBuf {
    let l = &rig.leg;
    let p = dir.join(name);
    std::fs::write(
        &p,
        format!(
            "[leg]\nl1_m = {}\nl2_m = {}\nm1_kg = {}\nm2_kg = {}\ngravity_m_s2 = {}\n\
             [sensors.imu]\ndistance_m = {}\n[simulation]\ncoulomb_smoothing_rad_s = {bench_vs}\n",
            l.l1_m, l.l2_m, l.m1_kg, l.m2_kg, l.gravity_m_s2, rig.sensors.imu.distance_m
        ),
    )
    .unwrap();
    p
}

fn import(csv: &Path, rig: &Path, out: &Path) {
    let st = leg()
        .arg("import")
        .arg(csv)
        .arg("--rig")
        .arg(rig)
        .arg("-o")
        .arg(out)
        .status()
        .expect("run leg import");
    assert!(st.success(), "leg import failed");
}

/// `leg identify --coulomb-smoothing auto` (the law chosen from the session) on MuJoCo data: the line
/// that names the law says how many other laws fit about as well, and ML-latent-q1 — the method the
/// law was chosen with — states the part of its σ that comes from the choice (in the table, the
/// JSON and the HTML report). Its σ is the σ it states when given the chosen law, with the law's
/// part added in quadrature; a method that did not choose the law states none.
#[test]
fn identify_states_what_choosing_the_friction_law_adds_to_the_latent_mls_sigma() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("mujoco.csv");
    let rig = other_leg_csv(0.004, 30.0, 33, &csv);
    let rig_file = sparse_rig(dir.path(), "rig.toml", &rig, 0.1);
    let mcap = dir.path().join("mujoco.mcap");
    import(&csv, &rig_file, &mcap);
    let identify = |law: &str, methods: &str, name: &str, html: Option<&Path>| {
        let json = dir.path().join(name);
        let mut c = leg();
        c.arg("identify")
            .arg(&mcap)
            .args([
                "--split",
                "0.5",
                "--coulomb-smoothing",
                law,
                "--methods",
                methods,
            ])
            .arg("--json")
            .arg(&json);
        if let Some(h) = html {
            c.arg("--report").arg(h);
        }
        let out = c.output().expect("run leg identify");
        assert!(
            out.status.success(),
            "stderr: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        (
            String::from_utf8_lossy(&out.stdout).into_owned(),
            read_json(&json),
        )
    };
    let html = dir.path().join("identify.html");
    let (stdout, v) = identify("auto", "wls_imu,ml_latent", "auto.json", Some(&html));
    assert!(stdout.contains("other laws fit about as well"), "{stdout}");
    assert!(stdout.contains("of it, law"), "{stdout}");
    let page = std::fs::read_to_string(&html).expect("html");
    assert!(page.contains("holds the friction law's part"));
    let settings = &v["settings"];
    assert!(
        settings.get("pivot_coulomb_smoothing_rad_s").is_none(),
        "the pivot shares the knee's width on this session: {settings}"
    );
    let chosen = settings["coulomb_smoothing_rad_s"].as_f64().expect("width");
    let (_, given) = identify(&chosen.to_string(), "ml_latent", "given.json", None);
    let method = |v: &serde_json::Value, id: &str| {
        v["methods"]
            .as_array()
            .expect("methods")
            .iter()
            .find(|m| m["id"] == id)
            .cloned()
            .expect("method")
    };
    assert_eq!(
        method(&v, "wls_imu").get("sigma_law"),
        Some(&serde_json::Value::Null)
    );
    let (auto, fixed) = (method(&v, "ml_latent"), method(&given, "ml_latent"));
    assert_eq!(fixed.get("sigma_law"), Some(&serde_json::Value::Null));
    let mut spread = 0;
    for j in 0..9 {
        let f = |m: &serde_json::Value, k: &str| m[k][j].as_f64().expect("σ");
        let (s, l, r) = (f(&auto, "sigma"), f(&auto, "sigma_law"), f(&fixed, "sigma"));
        assert!(
            (s * s - (r * r + l * l)).abs() <= 1e-9 * s * s,
            "β{}: σ {s} against the given law's {r} ⊕ the law's {l}",
            j + 1
        );
        spread += usize::from(l > 0.0);
    }
    assert!(spread > 0, "no β moves with the law");
}

/// The baseline's Coulomb law is chosen from the data: on sessions from MuJoCo (another leg, a
/// Coulomb law of width 0.02 or 0.004 rad/s), imported with rigs that differ only in
/// `simulation.coulomb_smoothing_rad_s` (0.1 and 0.02), `leg discrepancy` chooses the same law, within
/// 30 % of MuJoCo's width, and comes to the same verdict, and it never names an effect on these clean
/// sessions.
#[test]
fn the_verdict_on_independent_data_owes_nothing_to_the_simulation_setting() {
    let dir = tempfile::tempdir().expect("tempdir");
    for (vs, seed) in [(0.02, 31), (0.004, 32)] {
        let csv = dir.path().join(format!("mujoco-{vs}.csv"));
        let rig = other_leg_csv(vs, 40.0, seed, &csv);
        let mut seen = Vec::new();
        for bench_vs in [0.1, 0.02] {
            let rig_file = sparse_rig(
                dir.path(),
                &format!("rig-{vs}-{bench_vs}.toml"),
                &rig,
                bench_vs,
            );
            let mcap = dir.path().join(format!("mujoco-{vs}-{bench_vs}.mcap"));
            import(&csv, &rig_file, &mcap);
            let json = dir.path().join(format!("out-{vs}-{bench_vs}.json"));
            let out = discrepancy(&mcap, &["--split", "0.5", "--no-diagnostics"], &json, None);
            let stdout = String::from_utf8_lossy(&out.stdout);
            assert!(stdout.contains("Coulomb friction law: tanh(q̇/"), "{stdout}");
            let v = read_json(&json);
            let chosen = v["settings"]["coulomb_smoothing_rad_s"].as_f64().unwrap();
            eprintln!(
                "MuJoCo v_s {vs}, rig setting {bench_vs}: chose {chosen}; {}",
                v["final_verdict"]
            );
            // Within 30 % of MuJoCo's width. The knee's Coulomb column sees the reversals through
            // the same filter as q̈2 (`latent::through_knee_filter`); with an unfiltered column the
            // width follows the knee's acceleration at the reversals instead (1.6–5 times a
            // 0.004 rad/s law on the clean sessions of the family matrix).
            assert!(
                chosen > vs / 1.3 && chosen < 1.3 * vs,
                "v_s {vs}: chose {chosen}"
            );
            assert_eq!(
                v["effects"].as_array().map(Vec::len),
                Some(0),
                "{}",
                v["final_verdict"]
            );
            assert_ne!(
                v["final_verdict"]["kind"], "effect",
                "{}",
                v["final_verdict"]
            );
            seen.push((chosen, v["final_verdict"].clone(), v["gaps"].clone()));
        }
        assert_eq!(
            seen[0], seen[1],
            "the rig's simulation setting changed the outcome"
        );
    }
}

/// Stribeck friction stays a missing effect although the baseline chooses its own Coulomb width:
/// the width and the Stribeck velocity are searched jointly once it is added, after which nothing
/// is left (with the width alone re-chosen the pair stuck at a poorer optimum and left a residual).
#[test]
fn hidden_stribeck_is_named_though_the_baseline_chooses_its_coulomb_width() {
    let dir = tempfile::tempdir().expect("tempdir");
    let base = include_str!("../../configs/rig.toml");
    let on = base.replace(
        "[effects.stribeck]\nenabled = false",
        "[effects.stribeck]\nenabled = true",
    );
    assert_ne!(on, base, "the rig's Stribeck section moved");
    let rig = dir.path().join("rig.toml");
    std::fs::write(&rig, on).unwrap();
    let mcap = dir.path().join("s.mcap");
    sim(Some(&rig), "40", "1", &mcap);
    let json = dir.path().join("out.json");
    discrepancy(&mcap, &["--split", "0.5", "--no-diagnostics"], &json, None);
    let v = read_json(&json);
    let effects = v["effects"].as_array().unwrap();
    assert_eq!(effects.len(), 1, "{}", v["conclusion"]);
    assert_eq!(
        effects[0]["effect"], "stribeck_friction",
        "{}",
        v["conclusion"]
    );
    assert_eq!(
        v["final_verdict"]["kind"], "no_significant_missing_effect",
        "{}",
        v["conclusion"]
    );
    assert!(
        v["gaps"]["gap"]["reduction_percent"].as_f64().unwrap() >= 50.0,
        "{}",
        v["gaps"]
    );
    // The final width moved back towards the bench's 0.1 rad/s once the peak had its own term.
    let w = v["coulomb_vs_final_rad_s"].as_f64().unwrap();
    assert!(w > 0.05 && w < 0.2, "final width {w}");
}

/// The fast slice of the independent-family matrix (`leg study discrepancy --families fast`: eight
/// MuJoCo sessions of 30 s from the covering design — four friction laws including MuJoCo's own
/// `frictionloss`, three parameter sets, two excitations, both splits, three noise levels, with and
/// without an initial transient — four with one hidden effect, four clean). A hidden effect is never
/// mistaken for another: the workflow names it first (in at least three of the four, with no
/// spurious follow-up and ≥ 50 % of the held-out gap closed) or calls it ambiguous between it and
/// one other. No clean session names an effect; the clean sessions with an applied tanh law end in
/// "no significant missing effect", the `frictionloss` one (a law that sticks, which the default
/// baseline cannot follow) in that or "unexplained residual". With `--stick-phase`, `leg
/// discrepancy` on the kept clean sessions takes a stick band on the `frictionloss` one (a law that
/// holds the joint at rest) and none on the applied tanh law, and both end in "no significant
/// missing effect".
/// With `--keep`, every row's session and rig are written, and `leg discrepancy` on one of them
/// reaches the study's verdict.
/// Row 110 of the full design: a clean 60 s MuJoCo session with `frictionloss`, whose stick phase
/// no law of the baseline follows. A named candidate that fits that misfit at the reversals raises
/// χ² where both joints move; it is contradicted there, and nothing is named: the one iteration
/// ends in "unexplained residual" with it as the best partial candidate. (The stick band asked
/// then may turn the final verdict into "no significant missing effect" only by joining the model;
/// measured, none fits better on this row.) Every candidate's flag agrees with its own figures.
/// The knee cut-off is fixed at 80 Hz, where the row was built:
/// the 57 Hz chosen from its slow first half leaves the same verdict, but the cogging's gain where
/// the joints move is then only just negative (−5 ± 27 against an energy of 108), too small a
/// margin to test the contradiction on.
#[test]
fn on_a_clean_frictionloss_session_a_candidate_that_fits_only_the_reversals_is_contradicted() {
    let (_, v) = family_study_of(
        "full",
        "discrepancy",
        &[
            "--rows".as_ref(),
            "110".as_ref(),
            "--knee-cutoff".as_ref(),
            "80".as_ref(),
        ],
    );
    let r = clean_frictionloss_row(&v);
    let o = &r["outcome"];
    // The one iteration ends in "unexplained residual"; the stick band asked then
    // (`residual_band`) turns it into "no significant missing effect" only if it joined the model.
    assert_eq!(o["iterations"], 1, "{r}");
    let first = &o["first_verdict"];
    assert_eq!(first["kind"], "unexplained_residual", "{r}");
    let banded = o["residual_band_rad_s"].as_f64().unwrap() > 0.0;
    assert_eq!(
        o["final_verdict"]["kind"],
        if banded {
            "no_significant_missing_effect"
        } else {
            "unexplained_residual"
        },
        "{r}"
    );
    let supported = o["supported"].as_array().expect("supported");
    let mut contradicted = 0;
    for c in supported {
        let m = &c["moving"];
        let (gain, energy, se) = (
            m["gain"].as_f64().unwrap(),
            m["energy"].as_f64().unwrap(),
            m["gain_se"].as_f64().unwrap(),
        );
        assert_eq!(
            c["contradicted"].as_bool(),
            Some(gain < 0.0 && energy >= 1.96 * se),
            "{c}"
        );
        if c["contradicted"] == true {
            contradicted += 1;
            assert!(gain < -0.2 * energy, "{c}");
        }
    }
    assert!(contradicted >= 1, "{r}");
    assert_eq!(
        first["best_named"],
        supported
            .iter()
            .find(|c| c["contradicted"] == true)
            .unwrap()["effect"],
        "{r}"
    );
}

/// Row 107 of the full design: a clean 30 s MuJoCo multisine session with `frictionloss` (set B,
/// split 0.5). No tanh width follows a friction that holds the knee near its reversals, so the
/// generic detector finds a structured residual against knee velocity and no library effect is
/// supported: the first iteration ends in "unexplained residual". Asked then, a stick band fits
/// far better (its likelihood pays for the density it spreads over ±F_c) and leaves nothing
/// significant, so the band joins the model, the verdict is "no significant missing effect", and
/// nothing is named. The first iteration's verdict is the answer without the band, so the band is
/// what changes it.
#[test]
fn on_a_clean_frictionloss_session_the_structured_residual_is_the_knee_sticking() {
    let (_, v) = family_study_of("full", "discrepancy", &["--rows".as_ref(), "107".as_ref()]);
    let r = clean_frictionloss_row(&v);
    let o = &r["outcome"];
    // No band in the baseline: it is asked only before "unexplained residual".
    assert_eq!(o["stick_band_rad_s"].as_f64(), Some(0.0), "{r}");
    assert_eq!(o["first_verdict"]["kind"], "unexplained_residual", "{r}");
    assert!(o["residual_band_rad_s"].as_f64().unwrap() > 0.0, "{r}");
    assert_eq!(
        o["final_verdict"]["kind"], "no_significant_missing_effect",
        "{r}"
    );
}

/// The one row of a `--rows I` study: a clean `frictionloss` session that ran and named nothing.
fn clean_frictionloss_row(v: &serde_json::Value) -> &serde_json::Value {
    let runs = v["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 1);
    let r = &runs[0];
    assert_eq!(r["row"]["hidden"]["kind"], "clean", "{r}");
    assert_eq!(r["row"]["friction"]["law"], "frictionloss", "{r}");
    let o = &r["outcome"];
    assert!(o["error"].is_null(), "{r}");
    assert_eq!(o["named"].as_array().map(Vec::len), Some(0), "{r}");
    r
}

#[test]
fn the_family_matrix_slice_names_what_is_hidden_and_nothing_else() {
    let keep = tempfile::tempdir().expect("tempdir");
    let (stdout, v) = family_study("discrepancy", &["--keep".as_ref(), keep.path().as_os_str()]);
    assert!(stdout.contains("Hidden effect → first answer"), "{stdout}");
    let runs = v["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 8);
    let mut named_first = 0;
    for r in runs {
        let o = &r["outcome"];
        let hidden = &r["row"]["hidden"];
        let named: Vec<&str> = o["named"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n[0].as_str().unwrap())
            .collect();
        assert!(o["error"].is_null(), "{r}");
        // Without `--stick-phase` the baseline has none.
        assert_eq!(o["stick_band_rad_s"].as_f64(), Some(0.0), "{r}");
        if hidden["kind"] == "clean" {
            assert!(named.is_empty(), "a clean session named {named:?}: {r}");
            let kind = o["final_verdict"]["kind"].as_str().unwrap();
            if r["row"]["friction"]["law"] == "frictionloss" {
                assert!(
                    ["no_significant_missing_effect", "unexplained_residual"].contains(&kind),
                    "{r}"
                );
            } else {
                assert_eq!(kind, "no_significant_missing_effect", "{r}");
            }
        } else {
            let truth = hidden["effect"]["library"]
                .as_str()
                .expect("a library effect");
            if named.is_empty() {
                let first = &o["first_verdict"];
                assert_eq!(
                    first["kind"], "ambiguous",
                    "neither named nor ambiguous: {r}"
                );
                assert!(
                    first["effects"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .any(|e| e == truth),
                    "ambiguous without the hidden effect: {r}"
                );
                continue;
            }
            assert_eq!(named.first(), Some(&truth), "{r}");
            assert_eq!(named.len(), 1, "a spurious follow-up: {r}");
            assert!(o["gap_reduction_percent"].as_f64().unwrap() >= 50.0, "{r}");
            named_first += 1;
        }
    }
    assert!(
        named_first >= 3,
        "{named_first} of 4 hidden effects named first"
    );
    // Row 0 again, from the kept files, as a user would run it.
    let r0 = &runs[0];
    let again = rerun_kept(keep.path(), r0, &[]);
    assert_eq!(
        again["final_verdict"]["kind"],
        r0["outcome"]["final_verdict"]["kind"]
    );
    let named: Vec<&str> = again["effects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["effect"].as_str().unwrap())
        .collect();
    let study_named: Vec<&str> = r0["outcome"]["named"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n[0].as_str().unwrap())
        .collect();
    assert_eq!(named, study_named);
    // The clean sessions again with `--stick-phase`: MuJoCo's `frictionloss` (a constraint) holds a
    // joint at rest, an applied tanh law never does.
    let mut seen = 0;
    for r in runs
        .iter()
        .filter(|r| r["row"]["hidden"]["kind"] == "clean")
    {
        let law = r["row"]["friction"]["law"].as_str().unwrap();
        if law == "tanh" && seen & 1 != 0 || law == "frictionloss" && seen & 2 != 0 {
            continue;
        }
        seen |= if law == "tanh" { 1 } else { 2 };
        let v = rerun_kept(keep.path(), r, &["--stick-phase"]);
        let band = v["settings"]["stick_band_rad_s"].as_f64().unwrap();
        eprintln!(
            "{law} clean, --stick-phase: band {band}; {}",
            v["final_verdict"]
        );
        if law == "frictionloss" {
            assert!(
                band > 0.0,
                "no stick band on frictionloss: {}",
                v["settings"]
            );
        } else {
            assert_eq!(band, 0.0, "a stick band on a tanh law: {}", v["settings"]);
        }
        assert_eq!(
            v["final_verdict"]["kind"], "no_significant_missing_effect",
            "{law}: {}",
            v["conclusion"]
        );
    }
    assert_eq!(seen, 3, "the slice has clean sessions of both kinds");
}

/// Row 38 of the full design: a half-size current offset on a 30 s chirp session (tanh 0.004,
/// noise ×2, split 0.5). The offset and an asymmetric Coulomb level are one torque wherever the knee
/// moves (aliases), and both are supported. The data cannot choose between them, so they are no
/// ambiguity to test: the offset, of larger ΔBIC, is named with the asymmetry beside it as its
/// alias, at no more than half the pair's posterior (never high-confidence), and nothing else is
/// added.
#[test]
fn an_alias_is_named_beside_the_answer_without_high_confidence() {
    let keep = tempfile::tempdir().expect("tempdir");
    let (_, v) = family_study_of(
        "full",
        "discrepancy",
        &[
            "--rows".as_ref(),
            "38".as_ref(),
            "--keep".as_ref(),
            keep.path().as_os_str(),
        ],
    );
    let r = &v["runs"][0];
    assert_eq!(
        r["row"]["hidden"]["effect"]["library"], "current_offset",
        "{r}"
    );
    let named: Vec<&str> = r["outcome"]["named"]
        .as_array()
        .expect("named")
        .iter()
        .map(|n| n[0].as_str().unwrap())
        .collect();
    assert_eq!(named, ["current_offset"], "{r}");
    assert!(
        r["outcome"]["gap_reduction_percent"].as_f64().unwrap() >= 50.0,
        "{r}"
    );
    // The report of the same session: both supported, the offset named with its alias.
    let rep = rerun_kept(keep.path(), r, &[]);
    let it = &rep["iterations"][0];
    let supported = |e: &str| {
        it["candidates"]
            .as_array()
            .expect("candidates")
            .iter()
            .any(|c| c["effect"] == e && c["significant"] == true)
    };
    assert!(
        supported("current_offset") && supported("asymmetric_coulomb"),
        "{it}"
    );
    assert!(it["ambiguity"].is_null(), "aliases are no ambiguity: {it}");
    let verdict = &it["verdict"];
    assert_eq!(verdict["kind"], "effect", "{it}");
    assert_eq!(verdict["effect"], "current_offset", "{it}");
    assert_eq!(verdict["alias"], "asymmetric_coulomb", "{it}");
    let confidence = verdict["confidence"].as_f64().unwrap();
    assert!(confidence <= 0.5 + 1e-9, "{confidence}");
    assert_eq!(verdict["high_confidence"], false, "{it}");
    assert_eq!(
        rep["effects"].as_array().map(Vec::len),
        Some(1),
        "{}",
        rep["conclusion"]
    );
}

/// Row 69 of the full design: a half-size gyro bias on a 60 s `frictionloss` session with noise ×2.
/// The first iteration is ambiguous between Stribeck friction (ranked first: it fits the baseline's
/// misfit at the reversals) and the gyro bias, and each is needed given the other. In the model it
/// would join (its shape and the Coulomb width searched with it) the Stribeck term is not physical,
/// so the gyro bias, whose evidence did not rest on it, joins in its place and is the iteration's
/// answer; the gap closes, and nothing else is added.
#[test]
fn when_the_first_of_two_needed_effects_is_not_physical_the_other_joins() {
    let (_, v) = family_study_of("full", "discrepancy", &["--rows".as_ref(), "69".as_ref()]);
    let o = &v["runs"][0]["outcome"];
    assert!(o["error"].is_null(), "{o}");
    assert_eq!(
        v["runs"][0]["row"]["hidden"]["effect"]["library"], "gyro_bias",
        "{o}"
    );
    assert_eq!(o["first_verdict"]["kind"], "effect", "{o}");
    assert_eq!(o["first_verdict"]["effect"], "gyro_bias", "{o}");
    let named: Vec<&str> = o["named"]
        .as_array()
        .expect("named")
        .iter()
        .map(|n| n[0].as_str().unwrap())
        .collect();
    assert_eq!(named, ["gyro_bias"], "{o}");
    assert!(o["gap_reduction_percent"].as_f64().unwrap() >= 50.0, "{o}");
    // Stribeck friction was supported beside it and ranked first.
    let first = o["supported"]
        .as_array()
        .expect("supported")
        .iter()
        .find(|c| c["iteration"] == 1)
        .expect("a supported candidate");
    assert_eq!(first["effect"], "stribeck_friction", "{o}");
}

/// `leg discrepancy` on the session and rig a family study kept for run `r` (its split and seed),
/// with `extra` arguments; returns the JSON.
fn rerun_kept(keep: &Path, r: &serde_json::Value, extra: &[&str]) -> serde_json::Value {
    let i = r["index"].as_u64().unwrap();
    let csv = keep.join(format!("row-{i}.csv"));
    let rig = keep.join(format!("row-{i}.rig.toml")).display().to_string();
    let json = keep.join(format!("rerun-{i}-{}.json", extra.join("")));
    let split = r["row"]["split"].as_f64().unwrap().to_string();
    let seed = r["outcome"]["seed"].as_u64().unwrap().to_string();
    let mut args = vec![
        "--rig",
        &rig,
        "--split",
        &split,
        "--seed",
        &seed,
        "--no-diagnostics",
    ];
    args.extend_from_slice(extra);
    let out = discrepancy(&csv, &args, &json, None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    read_json(&json)
}

/// `--rows` outside the design and a `--keep` directory that already holds a row's file are refused
/// before any session is generated.
#[test]
fn a_family_row_outside_the_design_or_an_existing_kept_file_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let run = |extra: &[&std::ffi::OsStr]| {
        let out = leg()
            .env("LEG_PYTHON", "/nonexistent/python")
            .args(["study", "discrepancy", "--families", "fast"])
            .args(extra)
            .output()
            .expect("run leg study");
        assert!(!out.status.success(), "{extra:?} should fail");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let err = run(&["--rows".as_ref(), "3,99".as_ref()]);
    assert!(err.contains("row 99 is not in the design"), "{err}");
    let taken = dir.path().join("row-2.rig.toml");
    std::fs::write(&taken, "kept before").unwrap();
    let err = run(&[
        "--rows".as_ref(),
        "2".as_ref(),
        "--keep".as_ref(),
        dir.path().as_os_str(),
    ]);
    assert!(err.contains("row-2.rig.toml exists"), "{err}");
    assert_eq!(std::fs::read_to_string(&taken).unwrap(), "kept before");
    assert!(!dir.path().join("row-2.csv").exists());
}

/// `leg study identify --families fast`: the IMU-only latent ML on the slice's clean sessions made
/// 60 s long, against MuJoCo's truth. On the sessions with an applied tanh friction law β1–β5 are
/// within 0.3 %, the output names the friction law chosen for each session in the JSON, and the
/// stated σ covers at least 80 % of the β errors, more than the Cramér–Rao σ does.
#[test]
fn identification_on_the_family_slice_recovers_the_inertial_parameters() {
    let (_, v) = family_study("identify", &[]);
    let runs = v["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 4, "the slice's clean rows");
    let mut tanh = 0;
    // β errors within 3 σ: with the stated σ (robust ⊕ law), with the Cramér–Rao σ, and in all.
    let (mut covered, mut covered_model, mut all, mut law_spread) = (0, 0, 0, 0);
    for r in runs {
        assert!(r["error"].is_null(), "{r}");
        assert!(r["coulomb_vs_rad_s"].as_f64().unwrap() >= 0.0, "{r}");
        for j in 0..9 {
            let f = |k: &str| r[k][j].as_f64().unwrap();
            // The friction law's part of σ is worked out for every session.
            assert!(f("sigma_law") >= 0.0, "β{}: σ_law in {r}", j + 1);
            law_spread += usize::from(j >= 5 && f("sigma_law") > 0.0);
            let e = (f("beta") - f("beta_true")).abs();
            covered += usize::from(e <= 3.0 * f("sigma"));
            covered_model += usize::from(e <= 3.0 * f("sigma_model"));
            all += 1;
        }
        if r["row"]["friction"]["law"] != "tanh" {
            continue;
        }
        tanh += 1;
        for j in 0..5 {
            let (b, t) = (
                r["beta"][j].as_f64().unwrap(),
                r["beta_true"][j].as_f64().unwrap(),
            );
            let e = 100.0 * (b - t) / t;
            assert!(e.abs() < 0.3, "β{}: {e:+.3} % in {r}", j + 1);
        }
    }
    assert!(tanh >= 2, "{tanh} tanh sessions");
    assert!(
        law_spread > 0,
        "no friction β moved with the law in any session"
    );
    // The friction laws of the slice are not the model's: the Cramér–Rao σ, which assumes the model,
    // covers fewer of the errors than the σ the estimator states.
    assert!(
        covered > covered_model && 5 * covered >= 4 * all,
        "within 3σ: {covered}/{all} (Cramér–Rao σ: {covered_model}/{all})"
    );
}

/// `leg study STUDY --families fast --json … EXTRA` with the test venv's Python: its output and JSON.
fn family_study(study: &str, extra: &[&std::ffi::OsStr]) -> (String, serde_json::Value) {
    family_study_of("fast", study, extra)
}

fn family_study_of(
    slice: &str,
    study: &str,
    extra: &[&std::ffi::OsStr],
) -> (String, serde_json::Value) {
    let dir = tempfile::tempdir().expect("tempdir");
    let json = dir.path().join("study.json");
    let out = leg()
        .env("LEG_PYTHON", leg_tests::python())
        .args(["study", study, "--families", slice, "--json"])
        .arg(&json)
        .args(extra)
        .output()
        .expect("run leg study");
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{stdout}");
    (stdout, read_json(&json))
}
