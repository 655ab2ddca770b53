//! deploy/k8s: there is no Kubernetes cluster here, so the manifests are checked by parsing
//! them (PyYAML), by comparing what their containers run with what the Slurm scripts run, and
//! by running exactly those container commands, one per completion index, against local
//! folders standing in for the volumes.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{assert_same, bin, generate, ok, python, repo_file, tiny_config_scenes};
use serde_json::Value;

/// Every YAML document of `files`, as JSON; `None` where the tests skip for want of Python.
fn parse_yaml(files: &[&str]) -> Option<Vec<Vec<Value>>> {
    let py = python("PyYAML parse of deploy/k8s")?;
    let mut out = Vec::new();
    for f in files {
        let o = Command::new(&py)
            .args([
                "-c",
                "import json, sys, yaml; json.dump(list(yaml.safe_load_all(open(sys.argv[1]))), sys.stdout)",
            ])
            .arg(repo_file(f))
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{f} (PyYAML from tests/python-requirements.txt; rerun .ci/run if it is missing): {}",
            String::from_utf8_lossy(&o.stderr)
        );
        out.push(serde_json::from_slice(&o.stdout).unwrap());
    }
    Some(out)
}

/// The argument words of the `exec "$BIN" ...` line of a Slurm script, continuation lines
/// joined and shell quotes removed ("$BIN" itself excluded).
fn slurm_exec(script: &str) -> Vec<String> {
    let text = std::fs::read_to_string(repo_file(&format!("deploy/slurm/{script}"))).unwrap();
    let joined = text.replace("\\\n", " ");
    let line = joined
        .lines()
        .find(|l| l.trim_start().starts_with("exec \"$BIN\""))
        .unwrap_or_else(|| panic!("{script}: no exec \"$BIN\" line"));
    line.split_whitespace()
        .skip(2)
        .map(|w| w.trim_matches('"').to_string())
        .collect()
}

/// The flag names of an argument list, in order (values dropped).
fn flags(args: &[String]) -> Vec<&str> {
    args.iter()
        .filter(|a| a.starts_with("--"))
        .map(String::as_str)
        .collect()
}

/// The value after `flag`.
fn value<'a>(args: &'a [String], flag: &str) -> &'a str {
    let i = args
        .iter()
        .position(|a| a == flag)
        .unwrap_or_else(|| panic!("{flag} missing from {args:?}"));
    &args[i + 1]
}

fn strings(v: &Value) -> Vec<String> {
    v.as_array()
        .unwrap_or_else(|| panic!("not a list: {v}"))
        .iter()
        .map(|s| s.as_str().unwrap().to_string())
        .collect()
}

/// What a Job's one container runs and where its volumes come from.
struct JobSpec {
    job: Value,
    command: Vec<String>,
    /// mountPath -> the volume's source (`configMap` name or `persistentVolumeClaim` claim).
    mounts: Vec<(String, String)>,
}

fn job_spec(job: &Value) -> JobSpec {
    assert_eq!(job["kind"], "Job");
    let pod = &job["spec"]["template"]["spec"];
    assert_eq!(
        pod["restartPolicy"], "Never",
        "the Job, not the kubelet, retries"
    );
    let containers = pod["containers"].as_array().unwrap();
    assert_eq!(containers.len(), 1);
    let c = &containers[0];
    let mounts = c["volumeMounts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| {
            let vol = pod["volumes"]
                .as_array()
                .unwrap()
                .iter()
                .find(|v| v["name"] == m["name"])
                .unwrap_or_else(|| panic!("no volume {}", m["name"]));
            let source = if let Some(n) = vol["configMap"]["name"].as_str() {
                format!("configMap/{n}")
            } else if let Some(n) = vol["persistentVolumeClaim"]["claimName"].as_str() {
                format!("pvc/{n}")
            } else {
                panic!("volume {vol} is neither a ConfigMap nor a claim")
            };
            (m["mountPath"].as_str().unwrap().to_string(), source)
        })
        .collect();
    JobSpec {
        job: job.clone(),
        command: strings(&c["command"]),
        mounts,
    }
}

fn manifests() -> Option<(Vec<Value>, JobSpec, JobSpec)> {
    let docs = parse_yaml(&[
        "deploy/k8s/generate-job.yaml",
        "deploy/k8s/finalize-job.yaml",
    ])?;
    let kinds: Vec<Vec<&str>> = docs
        .iter()
        .map(|d| d.iter().map(|x| x["kind"].as_str().unwrap()).collect())
        .collect();
    assert_eq!(
        kinds,
        [
            vec!["ConfigMap", "PersistentVolumeClaim", "Job"],
            vec!["Job"]
        ]
    );
    let generate = job_spec(&docs[0][2]);
    let finalize = job_spec(&docs[1][0]);
    Some((docs[0].clone(), generate, finalize))
}

#[test]
fn the_manifests_run_what_the_slurm_scripts_run() {
    let Some((docs, gen, fin)) = manifests() else {
        return;
    };
    let (config_map, pvc) = (&docs[0], &docs[1]);
    assert_eq!(
        pvc["spec"]["accessModes"][0], "ReadWriteMany",
        "all pods share it"
    );
    let spec = &gen.job["spec"];
    assert_eq!(spec["completionMode"], "Indexed");
    assert!(spec["backoffLimitPerIndex"].as_u64().unwrap() >= 1);

    // The same subcommand and flags as the Slurm scripts; only the shard's source differs:
    // Slurm passes the array index as --shard K/N, Kubernetes puts the completion index in
    // JOB_COMPLETION_INDEX and the container names N with --shards.
    let sl_gen = slurm_exec("generate.sbatch");
    let sl_fin = slurm_exec("finalize.sbatch");
    assert_eq!(gen.command[0], "ballast-synth");
    assert_eq!(gen.command[1], sl_gen[0]);
    assert_eq!(sl_gen[0], "generate");
    assert_eq!(value(&sl_gen, "--shard"), "$INDEX/$SHARDS");
    let sl_flags: Vec<&str> = flags(&sl_gen)
        .into_iter()
        .map(|f| if f == "--shard" { "--shards" } else { f })
        .collect();
    assert_eq!(flags(&gen.command[1..]), sl_flags);
    assert_eq!(fin.command[0], "ballast-synth");
    assert_eq!(fin.command[1], sl_fin[0]);
    assert_eq!(flags(&fin.command[1..]), flags(&sl_fin));
    assert_eq!(
        sl_fin,
        [
            "generate",
            "--config",
            "$CONFIG",
            "--out",
            "$OUT",
            "--finalize"
        ]
    );

    // One shard per completion index; threads as many as the CPUs asked for.
    let shards = value(&gen.command, "--shards");
    assert_eq!(
        shards,
        spec["completions"].to_string(),
        "--shards vs completions"
    );
    let cpu = &spec["template"]["spec"]["containers"][0]["resources"]["requests"]["cpu"];
    assert_eq!(value(&gen.command, "--threads"), cpu.as_str().unwrap());

    // Both Jobs read the ConfigMap's config and write one dataset on the shared claim.
    assert_eq!(
        value(&gen.command, "--config"),
        value(&fin.command, "--config")
    );
    assert_eq!(value(&gen.command, "--out"), value(&fin.command, "--out"));
    assert_eq!(gen.mounts, fin.mounts);
    let source_of = |path: &str| -> &str {
        gen.mounts
            .iter()
            .find(|(m, _)| path.starts_with(&format!("{m}/")))
            .map(|(_, s)| s.as_str())
            .unwrap_or_else(|| panic!("{path} is on no mounted volume"))
    };
    let cfg = value(&gen.command, "--config");
    let cm_name = config_map["metadata"]["name"].as_str().unwrap();
    assert_eq!(source_of(cfg), format!("configMap/{cm_name}"));
    let key = Path::new(cfg).file_name().unwrap().to_str().unwrap();
    assert!(
        config_map["data"][key].is_string(),
        "ConfigMap has no {key}"
    );
    let pvc_name = pvc["metadata"]["name"].as_str().unwrap();
    assert_eq!(
        source_of(value(&gen.command, "--out")),
        format!("pvc/{pvc_name}")
    );

    // The ConfigMap's config is valid: with it, finalize gets past the config to the
    // (empty) dataset folder.
    let dir = tempfile::tempdir().unwrap();
    let shipped = dir.path().join(key);
    std::fs::write(&shipped, config_map["data"][key].as_str().unwrap()).unwrap();
    let o = bin()
        .args(["generate", "--config"])
        .arg(&shipped)
        .arg("--out")
        .arg(dir.path().join("ds"))
        .arg("--finalize")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("ds: not a dataset folder"),
        "{err}"
    );

    // The image the Jobs name is the one deploy/Dockerfile builds, with the binary on PATH.
    let image = gen.job["spec"]["template"]["spec"]["containers"][0]["image"]
        .as_str()
        .unwrap();
    assert_eq!(
        fin.job["spec"]["template"]["spec"]["containers"][0]["image"],
        image
    );
    let dockerfile = std::fs::read_to_string(repo_file("deploy/Dockerfile")).unwrap();
    assert!(dockerfile.contains(&format!("-t {image} .")), "{image}");
    assert!(dockerfile.contains("/usr/local/bin/ballast-synth"));
}

/// Maps a path inside the pod onto the local folder standing in for its volume.
fn local(path: &str, mounts: &[(String, String)], root: &Path) -> PathBuf {
    let (m, _) = mounts
        .iter()
        .find(|(m, _)| path.starts_with(&format!("{m}/")))
        .unwrap();
    root.join(m.trim_start_matches('/'))
        .join(&path[m.len() + 1..])
}

#[test]
fn the_container_commands_one_per_index_then_finalize_make_the_unsharded_dataset() {
    let Some((_, gen, fin)) = manifests() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    // The tiny config in the ConfigMap's place (the shipped one is a real-sized dataset).
    let cfg = local(value(&gen.command, "--config"), &gen.mounts, dir.path());
    std::fs::create_dir_all(cfg.parent().unwrap()).unwrap();
    let tiny = tiny_config_scenes(dir.path(), 2);
    std::fs::copy(&tiny, &cfg).unwrap();
    let completions = gen.job["spec"]["completions"].as_u64().unwrap();
    let run = |command: &[String], index: Option<u64>| {
        let mut c = bin();
        for a in &command[1..] {
            if a.starts_with('/') {
                c.arg(local(a, &gen.mounts, dir.path()));
            } else {
                c.arg(a);
            }
        }
        for (k, _) in std::env::vars_os() {
            if k.to_string_lossy().starts_with("SLURM_") {
                c.env_remove(k);
            }
        }
        c.env_remove("JOB_COMPLETION_INDEX");
        if let Some(i) = index {
            c.env("JOB_COMPLETION_INDEX", i.to_string());
        }
        c.output().unwrap()
    };
    let mut logs = Vec::new();
    for i in 0..completions {
        let o = run(&gen.command, Some(i));
        ok(&o);
        logs.push(String::from_utf8_lossy(&o.stderr).into_owned());
    }
    for (i, log) in logs.iter().enumerate() {
        assert!(
            log.contains(&format!("(shard {i}/{completions})")),
            "index {i}: {log}"
        );
    }
    ok(&run(&fin.command, None));
    let reference = dir.path().join("reference");
    ok(&generate(&tiny, &reference, &["--threads", "2"]));
    let out = local(value(&gen.command, "--out"), &gen.mounts, dir.path());
    assert_same(&reference, &out);
}
