//! The shipped Slurm scripts (deploy/slurm), unchanged, on a real one-node Slurm cluster
//! started from Debian's slurm-wlm and munge packages: a 4-task array plus a finalize job that
//! depends on it makes the same bytes as one unsharded run, and a task cancelled mid-scene and
//! submitted again completes the same dataset, finalize refusing while its scene is missing.
//!
//! Everything the cluster writes (munge key and socket, slurm.conf, state, spool, logs, job
//! output) lives in a private folder under target/; the daemons are children of the test and
//! are stopped by their process ids, on failure too. Without the packages the tests skip with
//! a notice, except in CI (`CI` set), where `.ci/run` installs them and a skip would hide a
//! regression.

mod common;

use std::collections::BTreeMap;
use std::ffi::OsStr;
use std::fs;
use std::io::Read;
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use common::{assert_same, check_with_python_tools, generate, ok, repo_file, tiny_config_scenes};

/// Array tasks, and so shards; the tiny config gets this many scenes (one per task).
const SHARDS: u32 = 4;
/// Slurm job states after which a job or task no longer changes.
const FINISHED: &[&str] = &[
    "COMPLETED",
    "FAILED",
    "CANCELLED",
    "TIMEOUT",
    "NODE_FAIL",
    "PREEMPTED",
    "BOOT_FAIL",
    "DEADLINE",
    "OUT_OF_MEMORY",
];

/// The programs the cluster needs, by absolute path.
struct Tools {
    munged: PathBuf,
    slurmctld: PathBuf,
    slurmd: PathBuf,
    sbatch: PathBuf,
    squeue: PathBuf,
    scancel: PathBuf,
    sinfo: PathBuf,
}

/// A program on PATH or in the sbin folders where Debian puts daemons (not on every PATH).
fn find(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain(["/usr/sbin", "/sbin", "/usr/bin"].map(PathBuf::from))
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// The Slurm and munge programs, or `None` (with a notice) where they are not installed;
/// in CI a missing one is a failure.
fn tools() -> Option<Tools> {
    let names = [
        "munged",
        "slurmctld",
        "slurmd",
        "sbatch",
        "squeue",
        "scancel",
        "sinfo",
    ];
    let found: Vec<Option<PathBuf>> = names.iter().map(|n| find(n)).collect();
    let missing: Vec<&str> = names
        .iter()
        .zip(&found)
        .filter(|(_, p)| p.is_none())
        .map(|(n, _)| *n)
        .collect();
    let why = if !missing.is_empty() {
        format!(
            "{} not found (apt-get install slurm-wlm munge, as .ci/run does)",
            missing.join(", ")
        )
    } else if !is_root() {
        "slurmd runs jobs as their users, so the cluster needs root".to_string()
    } else {
        String::new()
    };
    if !why.is_empty() {
        if std::env::var_os("CI").is_some() {
            panic!("CI is set but the Slurm test cannot run: {why}");
        }
        eprintln!("skipping the Slurm test: {why}");
        return None;
    }
    let mut f = found.into_iter().map(Option::unwrap);
    let mut next = || f.next().unwrap();
    Some(Tools {
        munged: next(),
        slurmctld: next(),
        slurmd: next(),
        sbatch: next(),
        squeue: next(),
        scancel: next(),
        sinfo: next(),
    })
}

fn is_root() -> bool {
    let status = fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("Uid:"))
        .and_then(|ids| ids.split_whitespace().next())
        == Some("0")
}

/// One cluster at a time: two would share the node name and compete for the two cores.
fn one_cluster_at_a_time() -> MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// Polls `done` every 20 ms until it holds or `limit` passes.
fn wait_for(limit: Duration, mut done: impl FnMut() -> bool) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        if done() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    done()
}

/// Two ports nobody listens on now (held together so they differ).
fn free_ports() -> (u16, u16) {
    let a = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let b = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    (
        a.local_addr().unwrap().port(),
        b.local_addr().unwrap().port(),
    )
}

/// A one-node Slurm cluster with its own munge daemon, all under one private folder.
struct Cluster {
    /// The private folder; also the submit directory, so job output files land here.
    dir: PathBuf,
    conf: PathBuf,
    tools: Tools,
    /// Daemons in start order (stopped in reverse).
    daemons: Vec<(&'static str, Child)>,
    /// Every job submitted, so that teardown can cancel what is still running.
    jobs: Mutex<Vec<String>>,
}

impl Cluster {
    fn start(tools: Tools, name: &str) -> Cluster {
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
            .join(format!("slurm-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        for sub in ["key", "sock", "state", "spool", "log"] {
            fs::create_dir_all(dir.join(sub)).unwrap();
        }
        // munged insists that nobody else can read its key or replace its socket.
        fs::set_permissions(dir.join("key"), fs::Permissions::from_mode(0o700)).unwrap();
        fs::set_permissions(dir.join("sock"), fs::Permissions::from_mode(0o755)).unwrap();
        let socket = dir.join("sock/munge.socket");
        assert!(
            socket.as_os_str().len() < 100,
            "{}: too long for a Unix socket path; use a shorter checkout path",
            socket.display()
        );
        let mut cluster = Cluster {
            conf: dir.join("slurm.conf"),
            dir,
            tools,
            daemons: Vec::new(),
            jobs: Mutex::new(Vec::new()),
        };
        let d = cluster.dir.clone();
        let mut key = vec![0u8; 1024];
        fs::File::open("/dev/urandom")
            .unwrap()
            .read_exact(&mut key)
            .unwrap();
        fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o400)
            .open(d.join("key/munge.key"))
            .and_then(|mut f| std::io::Write::write_all(&mut f, &key))
            .unwrap();
        let mut munged = Command::new(&cluster.tools.munged);
        munged
            .args(["--foreground", "--force"])
            .arg(opt("--socket", &socket))
            .arg(opt("--key-file", &d.join("key/munge.key")))
            .arg(opt("--pid-file", &d.join("sock/munged.pid")))
            .arg(opt("--seed-file", &d.join("key/munged.seed")))
            .arg(opt("--log-file", &d.join("log/munged.log")));
        cluster.spawn("munged", munged);
        cluster.await_daemon("munged", Duration::from_secs(20), |_| socket.exists());

        let host = fs::read_to_string("/proc/sys/kernel/hostname").unwrap();
        let host = host.trim().split('.').next().unwrap().to_string();
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let (ctld_port, slurmd_port) = free_ports();
        let p = |rel: &str| d.join(rel).display().to_string();
        // Addresses are given as 127.0.0.1 so that nothing depends on name resolution;
        // KillWait is short so a cancel takes effect at once; MinJobAge keeps finished jobs
        // visible to squeue for the whole test.
        let conf = format!(
            "ClusterName=ballast-ci
SlurmctldHost={host}(127.0.0.1)
SlurmctldPort={ctld_port}
SlurmdPort={slurmd_port}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket={socket}
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
KillWait=2
MinJobAge=3600
StateSaveLocation={state}
SlurmdSpoolDir={spool}
SlurmctldPidFile={ctld_pid}
SlurmdPidFile={slurmd_pid}
SlurmctldLogFile={ctld_log}
SlurmdLogFile={slurmd_log}
NodeName={host} NodeAddr=127.0.0.1 CPUs={cpus} RealMemory=1024 State=UNKNOWN
PartitionName=ci Nodes={host} Default=YES MaxTime=INFINITE State=UP
",
            socket = socket.display(),
            state = p("state"),
            spool = p("spool"),
            ctld_pid = p("slurmctld.pid"),
            slurmd_pid = p("slurmd.pid"),
            ctld_log = p("log/slurmctld.log"),
            slurmd_log = p("log/slurmd.log"),
        );
        fs::write(&cluster.conf, conf).unwrap();

        let mut ctld = Command::new(&cluster.tools.slurmctld);
        ctld.arg("-D").arg("-f").arg(&cluster.conf);
        cluster.spawn("slurmctld", ctld);
        cluster.await_daemon("slurmctld", Duration::from_secs(30), |c| {
            c.cmd(&c.tools.sinfo)
                .output()
                .is_ok_and(|o| o.status.success())
        });
        let mut slurmd = Command::new(&cluster.tools.slurmd);
        slurmd
            .arg("-D")
            .arg("-N")
            .arg(&host)
            .arg("-f")
            .arg(&cluster.conf);
        cluster.spawn("slurmd", slurmd);
        cluster.await_daemon("slurmd", Duration::from_secs(60), |c| {
            c.cmd(&c.tools.sinfo)
                .args(["-h", "-N", "-o", "%T"])
                .output()
                .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "idle")
        });
        cluster
    }

    fn spawn(&mut self, name: &'static str, mut cmd: Command) {
        let log = fs::File::create(self.dir.join(format!("log/{name}.out"))).unwrap();
        let child = cmd
            .env("SLURM_CONF", &self.conf)
            .stdin(Stdio::null())
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {name}: {e}"));
        self.daemons.push((name, child));
    }

    /// Waits until `ready`, failing early (with the logs) if the daemon exits.
    fn await_daemon(&mut self, name: &str, limit: Duration, ready: impl Fn(&Cluster) -> bool) {
        let t0 = Instant::now();
        loop {
            if ready(self) {
                return;
            }
            let child = &mut self.daemons.last_mut().unwrap().1;
            if let Some(status) = child.try_wait().unwrap() {
                panic!("{name} exited ({status}) while starting\n{}", self.logs());
            }
            if t0.elapsed() > limit {
                panic!("{name} not ready after {limit:?}\n{}", self.logs());
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// A Slurm client command for this cluster, run in its folder. Scheduler variables of an
    /// enclosing job would otherwise leak into our submissions.
    fn cmd(&self, program: &Path) -> Command {
        let mut c = Command::new(program);
        for (k, _) in std::env::vars_os() {
            let k = k.to_string_lossy();
            if k.starts_with("SLURM_") || k.starts_with("SBATCH_") || k.starts_with("SQUEUE_") {
                c.env_remove(&*k);
            }
        }
        c.env("SLURM_CONF", &self.conf)
            .env("BALLAST_SYNTH", env!("CARGO_BIN_EXE_ballast-synth"))
            .current_dir(&self.dir);
        c
    }

    /// `sbatch --parsable ARGS...`; the job id.
    fn sbatch<S: AsRef<OsStr>>(&self, args: &[S]) -> String {
        let o = self
            .cmd(&self.tools.sbatch)
            .arg("--parsable")
            .args(args)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "sbatch failed: {}\n{}",
            String::from_utf8_lossy(&o.stderr),
            self.logs()
        );
        let out = String::from_utf8_lossy(&o.stdout);
        let id = out.trim().split(';').next().unwrap().to_string();
        assert!(id.parse::<u64>().is_ok(), "sbatch printed {out:?}");
        self.jobs.lock().unwrap().push(id.clone());
        id
    }

    fn scancel(&self, job: &str) {
        let o = self.cmd(&self.tools.scancel).arg(job).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }

    /// State of every task of `job` (array tasks as `ID_K`), as squeue shows them.
    fn states(&self, job: &str) -> BTreeMap<String, String> {
        let o = self
            .cmd(&self.tools.squeue)
            .args(["-h", "-r", "-t", "all", "-j", job, "-o", "%i %T"])
            .output()
            .unwrap();
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter_map(|l| l.split_once(' '))
            .map(|(i, s)| (i.to_string(), s.trim().to_string()))
            .collect()
    }

    /// "STATE REASON" of a job that is not an array.
    fn reason(&self, job: &str) -> String {
        let o = self
            .cmd(&self.tools.squeue)
            .args(["-h", "-t", "all", "-j", job, "-o", "%T %r"])
            .output()
            .unwrap();
        String::from_utf8_lossy(&o.stdout).trim().to_string()
    }

    /// Waits until every task of `job` has finished; their final states.
    fn finish(&self, job: &str) -> BTreeMap<String, String> {
        let mut last = BTreeMap::new();
        let done = wait_for(Duration::from_secs(240), || {
            last = self.states(job);
            !last.is_empty() && last.values().all(|s| FINISHED.contains(&s.as_str()))
        });
        assert!(done, "job {job} still {last:?}\n{}", self.logs());
        last
    }

    /// A job's output file (named by the scripts' `--output` pattern), empty if absent.
    fn output(&self, file: &str) -> String {
        fs::read_to_string(self.dir.join(file)).unwrap_or_default()
    }

    /// The daemons' logs and every job output so far, for failure messages.
    fn logs(&self) -> String {
        let mut s = String::new();
        let mut files: Vec<PathBuf> = [self.dir.join("log"), self.dir.clone()]
            .iter()
            .flat_map(|d| fs::read_dir(d).into_iter().flatten())
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "out" || e == "log"))
            .collect();
        files.sort();
        for f in files {
            let text = fs::read_to_string(&f).unwrap_or_default();
            let tail: Vec<&str> = text.lines().rev().take(25).collect();
            s += &format!("== {}\n", f.display());
            for l in tail.iter().rev() {
                s += l;
                s.push('\n');
            }
        }
        s
    }
}

fn opt(name: &str, path: &Path) -> String {
    format!("{name}={}", path.display())
}

impl Drop for Cluster {
    fn drop(&mut self) {
        // Jobs first (a failed test may leave some running), then the daemons we started.
        let jobs = std::mem::take(&mut *self.jobs.lock().unwrap_or_else(|e| e.into_inner()));
        if !jobs.is_empty() {
            let _ = self
                .cmd(&self.tools.scancel)
                .args(&jobs)
                .stderr(Stdio::null())
                .status();
            wait_for(Duration::from_secs(15), || {
                self.cmd(&self.tools.squeue)
                    .args(["-h", "-t", "running,completing", "-o", "%i"])
                    .output()
                    .map_or(true, |o| o.stdout.is_empty())
            });
        }
        for (_, child) in self.daemons.iter_mut().rev() {
            let _ = Command::new("kill")
                .args(["-TERM", &child.id().to_string()])
                .status();
            let t0 = Instant::now();
            while matches!(child.try_wait(), Ok(None)) && t0.elapsed() < Duration::from_secs(10) {
                std::thread::sleep(Duration::from_millis(50));
            }
            let _ = child.kill();
            let _ = child.wait();
        }
        if std::thread::panicking() {
            eprintln!(
                "the Slurm cluster's files are kept in {}",
                self.dir.display()
            );
        } else {
            let _ = fs::remove_dir_all(&self.dir);
        }
    }
}

/// One unsharded `generate` run of `config`, the bytes the cluster's run must match. Each test
/// makes its own inside the cluster's folder (while the cluster works), so nothing outlives it.
fn reference(c: &Cluster, config: &Path) -> PathBuf {
    let out = c.dir.join("reference");
    ok(&generate(config, &out, &["--threads", "2"]));
    out
}

fn script(name: &str) -> PathBuf {
    repo_file(&format!("deploy/slurm/{name}"))
}

fn all(states: &BTreeMap<String, String>, want: &str) -> bool {
    states.values().all(|s| s == want)
}

#[test]
fn a_four_task_array_plus_finalize_equals_one_unsharded_run() {
    let Some(tools) = tools() else {
        return;
    };
    let _one = one_cluster_at_a_time();
    let t0 = Instant::now();
    let c = Cluster::start(tools, "array");
    let cfg = tiny_config_scenes(&c.dir, SHARDS / 2);
    let out = c.dir.join("ds");
    let array = c.sbatch(&[
        OsStr::new(&format!("--array=0-{}", SHARDS - 1)),
        // Two tasks at a time on two cores.
        OsStr::new("--cpus-per-task=1"),
        script("generate.sbatch").as_os_str(),
        cfg.as_os_str(),
        out.as_os_str(),
    ]);
    let fin = c.sbatch(&[
        OsStr::new(&format!("--dependency=afterok:{array}")),
        script("finalize.sbatch").as_os_str(),
        cfg.as_os_str(),
        out.as_os_str(),
    ]);
    let reference = reference(&c, &cfg);
    let tasks = c.finish(&array);
    assert_eq!(tasks.len(), SHARDS as usize, "{tasks:?}");
    assert!(all(&tasks, "COMPLETED"), "{tasks:?}\n{}", c.logs());
    let f = c.finish(&fin);
    assert!(all(&f, "COMPLETED"), "{f:?}\n{}", c.logs());
    for k in 0..SHARDS {
        let log = c.output(&format!("ballast-generate-{array}_{k}.out"));
        assert!(
            log.contains(&format!(
                "generating 1 of {SHARDS} scenes (shard {k}/{SHARDS})"
            )) && log.contains("1 scenes generated, 0 already complete"),
            "task {k}:\n{log}"
        );
    }
    let log = c.output(&format!("ballast-finalize-{fin}.out"));
    assert!(log.contains("gradation") && log.contains("fi39"), "{log}");
    assert_same(&reference, &out);
    check_with_python_tools(&out);
    eprintln!(
        "4-task array + finalize on Slurm: {:.1} s with the cluster's start",
        t0.elapsed().as_secs_f64()
    );
}

#[test]
fn a_cancelled_task_submitted_again_completes_the_same_dataset() {
    let Some(tools) = tools() else {
        return;
    };
    let _one = one_cluster_at_a_time();
    let t0 = Instant::now();
    let c = Cluster::start(tools, "cancel");
    let cfg = tiny_config_scenes(&c.dir, SHARDS / 2);
    let out = c.dir.join("ds");
    let generate_args = |array: &str, extra: &[&str]| -> Vec<std::ffi::OsString> {
        let mut v: Vec<std::ffi::OsString> = vec![
            format!("--array={array}").into(),
            "--cpus-per-task=1".into(),
            script("generate.sbatch").into(),
            cfg.clone().into(),
            out.clone().into(),
        ];
        v.extend(extra.iter().map(Into::into));
        v
    };
    let array = c.sbatch(&generate_args(&format!("0-{}", SHARDS - 1), &[]));
    // Submitted up front, as the README says; with a task cancelled it can never start.
    let waiting = c.sbatch(&[
        OsStr::new(&format!("--dependency=afterok:{array}")),
        script("finalize.sbatch").as_os_str(),
        cfg.as_os_str(),
        out.as_os_str(),
    ]);
    // Task 2 owns scene 2, one of the slower fi39 piles: cancel it inside that scene.
    let (k, scene) = (2, "s00002-fi39");
    let task = format!("{array}_{k}");
    let partial = out.join(format!("scenes/.partial-{scene}"));
    let running = wait_for(Duration::from_secs(120), || {
        partial.exists() && c.states(&array).get(&task).is_some_and(|s| s == "RUNNING")
    });
    assert!(running, "{task} never ran\n{}", c.logs());
    c.scancel(&task);
    let tasks = c.finish(&array);
    for (t, s) in &tasks {
        let want = if *t == task { "CANCELLED" } else { "COMPLETED" };
        assert_eq!(s, want, "{t}: {tasks:?}\n{}", c.logs());
    }
    assert!(
        !out.join("scenes").join(scene).exists(),
        "{scene} was completed before the cancel reached it"
    );
    assert!(!out.join("dataset.json").exists());
    let mut reason = String::new();
    let never = wait_for(Duration::from_secs(30), || {
        reason = c.reason(&waiting);
        reason == "PENDING DependencyNeverSatisfied"
    });
    assert!(never, "finalize after the cancel: {reason}");
    c.scancel(&waiting);

    // Finalize refuses, naming exactly the missing scene.
    let fin = c.sbatch(&[
        script("finalize.sbatch").as_os_str(),
        cfg.as_os_str(),
        out.as_os_str(),
    ]);
    assert!(all(&c.finish(&fin), "FAILED"), "{}", c.logs());
    let log = c.output(&format!("ballast-finalize-{fin}.out"));
    assert!(
        log.contains(&format!(
            "1 of {SHARDS} scenes are not complete yet: {scene}"
        )) && !log.contains("panicked"),
        "{log}"
    );
    assert!(!out.join("dataset.json").exists());

    // A one-task array alone would be a plan of one shard; the script refuses it clearly.
    let bad = c.sbatch(&generate_args(&k.to_string(), &[]));
    assert!(all(&c.finish(&bad), "FAILED"), "{}", c.logs());
    let log = c.output(&format!("ballast-generate-{bad}_{k}.out"));
    assert!(
        log.contains(&format!("array index {k} is not below the shard count '1'"))
            && log.contains(&format!("sbatch --array={k} generate.sbatch")),
        "{log}"
    );

    // Submitted again with the shard count, the index redoes its scene; finalize follows.
    let again = c.sbatch(&generate_args(&k.to_string(), &[&SHARDS.to_string()]));
    let fin = c.sbatch(&[
        OsStr::new(&format!("--dependency=afterok:{again}")),
        script("finalize.sbatch").as_os_str(),
        cfg.as_os_str(),
        out.as_os_str(),
    ]);
    let reference = reference(&c, &cfg);
    assert!(all(&c.finish(&again), "COMPLETED"), "{}", c.logs());
    assert!(all(&c.finish(&fin), "COMPLETED"), "{}", c.logs());
    let log = c.output(&format!("ballast-generate-{again}_{k}.out"));
    assert!(
        log.contains(&format!(
            "generating 1 of {SHARDS} scenes (shard {k}/{SHARDS})"
        )) && log.contains("1 scenes generated, 0 already complete"),
        "{log}"
    );
    // Same files, same bytes: no partial folder left over, no scene twice.
    assert_same(&reference, &out);
    eprintln!(
        "cancel, refused finalize, resubmission on Slurm: {:.1} s with the cluster's start",
        t0.elapsed().as_secs_f64()
    );
}
