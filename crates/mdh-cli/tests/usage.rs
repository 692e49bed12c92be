//! The command line's errors: usage errors are clap's (exit 2), bad values and refused commands
//! exit 1 with a message naming what is wrong, and an incomplete folder is reported as such.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn mdh(args: &[&str]) -> Output {
    mdh_with(args, &[])
}

/// `mdh` with extra environment variables.
fn mdh_with(args: &[&str], vars: &[(&str, &str)]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mdh"))
        .args(args)
        .envs(vars.iter().copied())
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn toy() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/toy.json")
}

#[test]
fn usage_errors_exit_2_and_value_errors_exit_1() {
    let toy = toy();
    let toy = toy.to_str().unwrap();
    let o = mdh(&["run", toy, "--shard", "4/3"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("expected I/N"), "{}", stderr(&o));
    let o = mdh(&["run", toy, "--compare", "papr"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("paper"), "{}", stderr(&o));
    let o = mdh(&["run", toy, "--resume"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "--resume is gone: resuming is the default"
    );

    let dir = std::env::temp_dir().join(format!("mdh-usage-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("out");
    let out = out.to_str().unwrap();
    let o = mdh(&[
        "run",
        toy,
        "--threads",
        "100000",
        "--output",
        out,
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("100000 worker threads"),
        "{}",
        stderr(&o)
    );

    let bad = dir.join("bad.json");
    let text = std::fs::read_to_string(toy)
        .unwrap()
        .replace("\"runs\": 40", "\"runs\": 0");
    std::fs::write(&bad, text).unwrap();
    let o = mdh(&["check", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("`runs`") && stderr(&o).contains("bad.json"),
        "{}",
        stderr(&o)
    );
    let o = mdh(&["check", toy]);
    assert!(o.status.success());

    // A finished run, then one line lost: report still summarises, and says what is missing.
    let o = mdh(&["run", toy, "--output", out, "--runs", "3", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let runs = Path::new(out).join("runs.jsonl");
    let text = std::fs::read_to_string(&runs).unwrap();
    std::fs::write(
        &runs,
        text.lines()
            .skip(1)
            .map(|l| format!("{l}\n"))
            .collect::<String>(),
    )
    .unwrap();
    let o = mdh(&["report", out]);
    assert!(o.status.success());
    assert!(stderr(&o).contains("incomplete: 1 of"), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A bad `MDH_SIMD` is an environment setting, reported as itself (not as a config field) with
/// exit 1 before any config is read; `portable` is always accepted.
#[test]
fn a_bad_vector_level_is_named_as_the_environment_variable() {
    let toy = toy();
    let toy = toy.to_str().unwrap();
    let o = mdh_with(&["check", toy], &[("MDH_SIMD", "sse9")]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("MDH_SIMD = sse9") && err.contains("auto, avx512, avx2, portable"));
    assert!(!err.contains("config field"), "{err}");
    let o = mdh_with(&["check", toy], &[("MDH_SIMD", "portable")]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

#[test]
fn run_never_writes_over_its_own_input_config() {
    let dir = std::env::temp_dir().join(format!("mdh-own-config-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(toy()).unwrap()).unwrap();
    c["output"] = dir.to_str().unwrap().into();
    let own = dir.join("config.json");
    let text = serde_json::to_string_pretty(&c).unwrap();
    std::fs::write(&own, &text).unwrap();
    let o = mdh(&["run", own.to_str().unwrap(), "--runs", "3", "--quiet"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("rewrites"), "{}", stderr(&o));
    assert_eq!(
        std::fs::read_to_string(&own).unwrap(),
        text,
        "the input config was rewritten"
    );
    // A folder's own config.json as written by run resumes it unchanged.
    let other = dir.join("elsewhere.json");
    std::fs::write(&other, &text).unwrap();
    let o = mdh(&["run", other.to_str().unwrap(), "--runs", "1", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let written = std::fs::read_to_string(&own).unwrap();
    let o = mdh(&["run", own.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(&own).unwrap(), written);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs a freshly copied binary. While another test thread forks, the child can briefly hold the
/// copy's write handle, and exec fails with "text file busy": wait and try again.
fn output_of_copy(c: &mut Command) -> Output {
    for _ in 0..50 {
        match c.output() {
            Err(e) if e.kind() == std::io::ErrorKind::ExecutableFileBusy => {
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            r => return r.unwrap(),
        }
    }
    c.output().unwrap()
}

#[test]
fn messages_and_hints_carry_the_binary_s_own_name() {
    // An outside binary built with `main_with` is the same program under another name.
    let dir = std::env::temp_dir().join(format!("mdh-own-name-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let tool = dir.join("my-tool");
    std::fs::copy(env!("CARGO_BIN_EXE_mdh"), &tool).unwrap();
    let out = dir.join("out");
    let toy = toy();
    let mut o = Command::new(&tool);
    o.args([
        "run",
        toy.to_str().unwrap(),
        "--shard",
        "1/2",
        "--runs",
        "1",
        "--quiet",
    ])
    .args(["--output", out.to_str().unwrap()]);
    let o = output_of_copy(&mut o);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("run `my-tool merge"), "{stdout}");
    let o = output_of_copy(Command::new(&tool).args(["check", "/no/such/config.json"]));
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).starts_with("my-tool: "), "{}", stderr(&o));
    let o = output_of_copy(Command::new(&tool).arg("--help"));
    assert!(String::from_utf8_lossy(&o.stdout).contains("Usage: my-tool"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// `mdh tune`: a target outside (0, 1) exits 1 naming it, a missing target is a usage error, and
/// a tune whose kinds reach no target writes its report and exits 1 saying the best found.
#[test]
fn tune_names_a_bad_target_and_exits_1_when_no_weight_reaches_it() {
    let toy = toy();
    let toy = toy.to_str().unwrap();
    let dir = std::env::temp_dir().join(format!("mdh-cli-tune-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.to_str().unwrap();
    let o = mdh(&["tune", toy, "--output", out]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--target"), "{}", stderr(&o));
    let o = mdh(&["tune", toy, "--target", "1.5", "--output", out]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("target"), "{}", stderr(&o));
    // The toy's random planner succeeds in time in about a third of the runs whatever w is.
    let o = mdh(&[
        "tune",
        toy,
        "--target",
        "0.95",
        "--budget",
        "40",
        "--grid-points",
        "5",
        "--quiet",
        "--output",
        out,
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("best found"), "{}", stderr(&o));
    assert!(dir.join("tune.md").is_file() && dir.join("tune.json").is_file());
    let _ = std::fs::remove_dir_all(&dir);
}
