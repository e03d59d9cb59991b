//! `reproduce-table --launcher slurm` against a real Slurm: a one-node cluster (Debian's `slurm-wlm` and
//! `munge`, started here from their own config under a temporary directory, stopped at the end by their PIDs).
//!
//! 0. An unknown partition is refused before anything is submitted.
//! 1. The sparse-reach smoke grid submitted as a job array, waited for, collected: the tables equal a local
//!    run's bit for bit.
//! 2. A longer grid, one task at a time: one task cancelled mid-run (`scancel`: SIGTERM, then SIGKILL), one
//!    killed outright (SIGKILL), one requeued (`scontrol requeue`, as a preemption does: it resumes within the
//!    array); the resubmission submits only the first two, resumes them from their checkpoints, and the
//!    collected tables equal a local run's.
//!
//! Needs root (the daemons run as root) and the packages: `apt-get install slurm-wlm munge`, as `.ci/run`
//! does. Run with `cargo test -p xtask --test slurm -- --ignored`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const XTASK: &str = env!("CARGO_BIN_EXE_xtask");

/// The cluster: its config and the daemons' PIDs, stopped when dropped.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
    pids: Vec<(String, u32)>,
}

fn sh(cmd: &mut Command) -> Output {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("could not run {cmd:?}: {e}"));
    if !out.status.success() {
        panic!(
            "{cmd:?} failed ({}):\n{}\n{}",
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    out
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("0.0.0.0:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn read_pid(path: &Path) -> u32 {
    let t0 = Instant::now();
    loop {
        if let Ok(t) = std::fs::read_to_string(path)
            && let Ok(p) = t.trim().parse()
        {
            return p;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "no PID in {}",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

impl Cluster {
    fn start() -> Self {
        for bin in [
            "munged",
            "mungekey",
            "slurmctld",
            "slurmd",
            "sbatch",
            "squeue",
            "scancel",
        ] {
            let path = std::env::var_os("PATH").unwrap_or_default();
            assert!(
                std::env::split_paths(&path).any(|d| d.join(bin).is_file()),
                "`{bin}` is not installed: `apt-get install slurm-wlm munge` (Debian), as .ci/run does"
            );
        }
        // Short: munge's socket path must fit a Unix socket's 108 bytes.
        let dir = PathBuf::from(format!("/tmp/tag-slurm-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        for d in ["state", "spool", "log", "munge"] {
            std::fs::create_dir_all(dir.join(d)).unwrap();
        }
        let host = String::from_utf8(sh(Command::new("hostname").arg("-s")).stdout)
            .unwrap()
            .trim()
            .to_string();
        let key = dir.join("munge/munge.key");
        sh(Command::new("mungekey").arg("-c").arg("-k").arg(&key));
        let socket = dir.join("munge/munge.socket");
        let mut cluster = Cluster {
            conf: dir.join("slurm.conf"),
            dir: dir.clone(),
            pids: Vec::new(),
        };
        sh(Command::new("munged")
            .arg(format!("--key-file={}", key.display()))
            .arg(format!("--socket={}", socket.display()))
            .arg(format!(
                "--pid-file={}",
                dir.join("munge/munged.pid").display()
            ))
            .arg(format!(
                "--log-file={}",
                dir.join("munge/munged.log").display()
            ))
            .arg(format!("--seed-file={}", dir.join("munge/seed").display()))
            .arg("--force"));
        cluster
            .pids
            .push(("munged".into(), read_pid(&dir.join("munge/munged.pid"))));
        let d = dir.display();
        let conf = format!(
            "ClusterName=tagtest\nSlurmctldHost={host}\nSlurmctldPort={}\nSlurmdPort={}\n\
             AuthType=auth/munge\nAuthInfo=socket={}\nCredType=cred/munge\nSlurmUser=root\nSlurmdUser=root\n\
             StateSaveLocation={d}/state\nSlurmdSpoolDir={d}/spool\nSlurmctldPidFile={d}/slurmctld.pid\n\
             SlurmdPidFile={d}/slurmd.pid\nSlurmctldLogFile={d}/log/slurmctld.log\n\
             SlurmdLogFile={d}/log/slurmd.log\nProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\n\
             SchedulerType=sched/backfill\nSelectType=select/cons_tres\nSelectTypeParameters=CR_CPU\n\
             ReturnToService=2\nMpiDefault=none\nJobCompType=jobcomp/none\n\
             AccountingStorageType=accounting_storage/none\nKillWait=10\nMinJobAge=600\n\
             NodeName={host} CPUs=2 State=UNKNOWN\n\
             PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP\n",
            free_port(),
            free_port(),
            socket.display()
        );
        std::fs::write(&cluster.conf, conf).unwrap();
        std::fs::write(
            dir.join("cgroup.conf"),
            "CgroupPlugin=cgroup/v1\nIgnoreSystemd=yes\n",
        )
        .unwrap();
        for daemon in ["slurmctld", "slurmd"] {
            sh(Command::new(daemon).arg("-f").arg(&cluster.conf));
            let pid = read_pid(&dir.join(format!("{daemon}.pid")));
            cluster.pids.push((daemon.into(), pid));
        }
        // The node comes up `unk` and turns `idle` once slurmd has registered.
        let t0 = Instant::now();
        loop {
            let o = cluster
                .cmd("sinfo")
                .args(["-h", "-o", "%T"])
                .output()
                .unwrap();
            if String::from_utf8_lossy(&o.stdout).trim() == "idle" {
                break;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(60),
                "the node did not come up: {}",
                String::from_utf8_lossy(&o.stdout)
            );
            std::thread::sleep(Duration::from_millis(500));
        }
        cluster
    }

    /// A command that talks to this cluster.
    fn cmd(&self, prog: &str) -> Command {
        let mut c = Command::new(prog);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    fn xtask(&self, args: &[String]) -> String {
        let out = sh(self
            .cmd(XTASK)
            .args(args)
            .env("TAG_CHECKPOINT_EVERY_S", "0"));
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// This user's array tasks in the queue: (index, state).
    fn queue(&self, job: &str) -> Vec<(usize, String)> {
        let o = sh(self
            .cmd("squeue")
            .args(["--me", "-h", "-r", "-o", "%F %K %T"]));
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter_map(|l| {
                let w: Vec<&str> = l.split_whitespace().collect();
                (w.len() == 3 && w[0] == job).then(|| (w[1].parse().unwrap(), w[2].to_string()))
            })
            .collect()
    }

    fn wait_for(&self, job: &str, limit: Duration) {
        let t0 = Instant::now();
        while !self.queue(job).is_empty() {
            assert!(
                t0.elapsed() < limit,
                "job {job} still queued after {limit:?}: {:?}",
                self.queue(job)
            );
            std::thread::sleep(Duration::from_millis(500));
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        for (name, pid) in self.pids.iter().rev() {
            let _ = Command::new("kill").arg(pid.to_string()).status();
            let t0 = Instant::now();
            while Path::new(&format!("/proc/{pid}")).exists()
                && t0.elapsed() < Duration::from_secs(10)
            {
                std::thread::sleep(Duration::from_millis(100));
            }
            if Path::new(&format!("/proc/{pid}")).exists() {
                eprintln!("{name} ({pid}) did not stop on SIGTERM; killing it");
                let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
            }
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The job id in `submitted N cell(s) as Slurm job array J (...`.
fn submitted(stdout: &str) -> (usize, String) {
    let line = stdout
        .lines()
        .find(|l| l.starts_with("submitted "))
        .unwrap_or_else(|| panic!("no submission in:\n{stdout}"));
    let w: Vec<&str> = line.split_whitespace().collect();
    (w[1].parse().unwrap(), w[7].to_string())
}

/// `reproduce-table` on `grid` into `out`, with `extra` options.
fn reproduce_args(grid: &[&str], out: &Path, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = vec!["reproduce-table".into()];
    v.extend(grid.iter().map(|x| x.to_string()));
    v.extend(["--out".into(), out.display().to_string()]);
    v.extend(extra.iter().map(|x| x.to_string()));
    v
}

fn fresh_exists(name: &str) -> bool {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(name)
        .exists()
}

fn fresh(name: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&p);
    p
}

/// `results.json` without wall times, and the tables' Markdown.
fn tables_of(dir: &Path) -> (serde_json::Value, Vec<String>) {
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(m) => {
                m.remove("wall_time_s");
                m.values_mut().for_each(strip);
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    strip(&mut v);
    let mut md: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("table-")
        })
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect();
    md.sort();
    (v, md)
}

fn assert_same_tables(local: &Path, cluster: &Path) {
    let (a, b) = (tables_of(local), tables_of(cluster));
    assert!(!a.1.is_empty());
    assert!(a.1 == b.1, "the tables' Markdown differs");
    assert!(a.0 == b.0, "results.json differs beyond wall times");
}

#[test]
#[ignore = "needs root and Debian's slurm-wlm and munge; .ci/run runs it"]
fn a_slurm_run_equals_a_local_run_and_a_killed_task_resumes_from_its_checkpoint() {
    let cluster = Cluster::start();

    // 0. A partition the cluster lacks is refused before anything is submitted.
    let bad = cluster
        .cmd(XTASK)
        .args([
            "reproduce-table",
            "--preset",
            "smoke",
            "--table",
            "1",
            "--launcher",
            "slurm",
        ])
        .args(["--partition", "no-such-partition", "--out"])
        .arg(fresh("slurm-bad-partition"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        !bad.status.success() && err.contains("no partition \"no-such-partition\""),
        "{err}"
    );
    assert!(!fresh_exists("slurm-bad-partition/slurm"));

    // 1. The smoke grid of Tables I–III through the cluster, then collected.
    let (on_slurm, local) = (fresh("slurm-smoke"), fresh("slurm-smoke-local"));
    let grid = ["--preset", "smoke", "--table", "1,2,3"];
    let s = |out: &Path, extra: &[&str]| reproduce_args(&grid, out, extra);
    let first = cluster.xtask(&s(
        &on_slurm,
        &["--launcher", "slurm", "--max-parallel", "2"],
    ));
    let (n, job) = submitted(&first);
    assert!(n >= 10, "{first}");
    cluster.wait_for(&job, Duration::from_secs(600));
    let status = cluster.xtask(&s(&on_slurm, &["--status"]));
    assert!(status.contains(&format!("{n} finished")), "{status}");
    // Every cell finished: the same command renders the tables instead of submitting.
    let again = cluster.xtask(&s(&on_slurm, &["--launcher", "slurm"]));
    assert!(again.contains("every cell is finished"), "{again}");
    cluster.xtask(&s(&local, &[]));
    assert_same_tables(&local, &on_slurm);

    // 2. Longer cells, one task at a time; one cancelled and one killed mid-run, then resubmitted.
    let (on_slurm, local) = (fresh("slurm-kill"), fresh("slurm-kill-local"));
    let grid = ["--preset", "smoke", "--table", "3", "--epochs", "300"];
    let s = |out: &Path, extra: &[&str]| reproduce_args(&grid, out, extra);
    let first = cluster.xtask(&s(
        &on_slurm,
        &["--launcher", "slurm", "--max-parallel", "1"],
    ));
    let (n, job) = submitted(&first);
    let cells: Vec<String> = std::fs::read_to_string(
        std::fs::read_dir(on_slurm.join("slurm"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.join("cells.txt").is_file())
            .unwrap()
            .join("cells.txt"),
    )
    .unwrap()
    .lines()
    .map(|l| l.to_string())
    .collect();
    assert_eq!(cells.len(), n);
    // Waits until task `i` runs and its cell has a checkpoint, then signals it.
    let interrupt = |i: usize, how: &str| {
        let ckpt = on_slurm
            .join("cells")
            .join(&cells[i])
            .join("checkpoint/checkpoint.json");
        let t0 = Instant::now();
        while !ckpt.is_file() {
            assert!(
                t0.elapsed() < Duration::from_secs(300),
                "task {i} never checkpointed"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        match how {
            // The task's process killed outright, as the OOM killer or a lost node would.
            "SIGKILL" => {
                let record = on_slurm.join("tasks").join(format!("{}.json", cells[i]));
                let r: serde_json::Value =
                    serde_json::from_str(&std::fs::read_to_string(record).unwrap()).unwrap();
                sh(Command::new("kill").args(["-9", &r["pid"].to_string()]));
            }
            // Back to the queue, as a preemption with `--requeue` does: the task runs again in the same array.
            "requeue" => {
                sh(cluster
                    .cmd("scontrol")
                    .arg("requeue")
                    .arg(format!("{job}_{i}")));
            }
            // Slurm's cancel: SIGTERM, then SIGKILL after KillWait.
            _ => {
                sh(cluster.cmd("scancel").arg(format!("{job}_{i}")));
            }
        }
    };
    // Learner cells only: the GP cell (the teacher alone) writes no checkpoint.
    let plan = tag_bench::plan::Plan::load(&tag_bench::plan::ReproduceOptions {
        root: Path::new(env!("CARGO_MANIFEST_DIR")).join(".."),
        out: on_slurm.clone(),
        tables: vec![3],
        preset: "smoke".into(),
        jobs: 1,
        seeds: None,
        epochs: Some(300),
        env: None,
        reading: None,
        algorithms: None,
        progress: false,
    })
    .unwrap();
    let learners: Vec<usize> = (0..n)
        .filter(|&i| {
            plan.cells()
                .iter()
                .any(|c| c.id == cells[i] && c.config.algorithm.id() != "gp")
        })
        .collect();
    assert!(learners.len() >= 2, "{learners:?}");
    assert_eq!(learners.len(), 3, "SAC, TAE-SAC and TAG-SAC");
    interrupt(learners[0], "scancel");
    interrupt(learners[1], "SIGKILL");
    interrupt(learners[2], "requeue");
    cluster.wait_for(&job, Duration::from_secs(900));
    let sub1 = std::fs::read_dir(on_slurm.join("slurm"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.join("cells.txt").is_file())
        .unwrap();
    let requeued =
        std::fs::read_to_string(sub1.join("logs").join(format!("{}.out", learners[2]))).unwrap();
    assert!(
        requeued.contains("resuming from its checkpoint"),
        "the requeued task did not resume:\n{requeued}"
    );
    let status = cluster.xtask(&s(&on_slurm, &["--status"]));
    assert!(
        status.contains("stopped") && status.contains("lost"),
        "{status}"
    );
    let second = cluster.xtask(&s(&on_slurm, &["--launcher", "slurm"]));
    let (n2, job2) = submitted(&second);
    assert_eq!(
        n2, 2,
        "only the two interrupted cells are submitted again:\n{second}"
    );
    cluster.wait_for(&job2, Duration::from_secs(900));
    let sub2 = std::fs::read_dir(on_slurm.join("slurm"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("cells.txt").is_file())
        .max()
        .unwrap();
    for i in 0..2 {
        let log = std::fs::read_to_string(sub2.join("logs").join(format!("{i}.out"))).unwrap();
        assert!(
            log.contains("resum"),
            "task {i} of the resubmission did not resume:\n{log}"
        );
    }
    let collected = cluster.xtask(&s(&on_slurm, &["--collect"]));
    assert!(collected.contains("0 not finished"), "{collected}");
    cluster.xtask(&s(&local, &[]));
    assert_same_tables(&local, &on_slurm);
}
