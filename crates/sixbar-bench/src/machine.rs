//! What the numbers were measured on: CPU, cores, load, kernel, clock source.

use serde::{Deserialize, Serialize};

/// A note on the machine, taken when the benchmark starts, so that a reader can judge the
/// numbers (a loaded 2-core VM has other tails than an idle, isolated 16-core host).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MachineInfo {
    /// `model name` of the first CPU in `/proc/cpuinfo` ("unknown" if not readable).
    pub cpu_model: String,
    /// CPUs online (`sysconf(_SC_NPROCESSORS_ONLN)`).
    pub cores_online: usize,
    /// CPUs this process may run on (its affinity mask).
    pub cores_allowed: usize,
    /// 1, 5 and 15 minute load averages from `/proc/loadavg` at the start.
    pub load_average: [f64; 3],
    /// Kernel release (`uname -r`).
    pub kernel: String,
    /// The clock source behind `CLOCK_MONOTONIC` (e.g. `tsc`, `kvm-clock`).
    pub clocksource: String,
    /// Whether the process may use SCHED_FIFO (it does not; reported for context).
    pub realtime_scheduling_allowed: bool,
}

impl MachineInfo {
    /// Reads the machine's description from `/proc` and `/sys`; fields that cannot be read are
    /// reported as "unknown" / zero rather than failing the benchmark.
    pub fn collect() -> Self {
        let read = |p: &str| std::fs::read_to_string(p).unwrap_or_default();
        let cpu_model =
            parse_cpu_model(&read("/proc/cpuinfo")).unwrap_or_else(|| "unknown".to_owned());
        // SAFETY: sysconf has no memory-safety preconditions.
        let online = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
        let load_average = parse_loadavg(&read("/proc/loadavg")).unwrap_or([0.0; 3]);
        let kernel = read("/proc/sys/kernel/osrelease").trim().to_owned();
        let clocksource = read("/sys/devices/system/clocksource/clocksource0/current_clocksource")
            .trim()
            .to_owned();
        Self {
            cpu_model,
            cores_online: usize::try_from(online).unwrap_or(0),
            cores_allowed: crate::affinity::allowed_cpus()
                .map(|c| c.len())
                .unwrap_or(0),
            load_average,
            kernel: if kernel.is_empty() {
                "unknown".to_owned()
            } else {
                kernel
            },
            clocksource: if clocksource.is_empty() {
                "unknown".to_owned()
            } else {
                clocksource
            },
            realtime_scheduling_allowed: rt_allowed(),
        }
    }

    /// One line for the text output.
    pub fn summary(&self) -> String {
        format!(
            "{} ({} CPUs online, {} allowed), load average {:.2} {:.2} {:.2}, Linux {}, clock source {}",
            self.cpu_model,
            self.cores_online,
            self.cores_allowed,
            self.load_average[0],
            self.load_average[1],
            self.load_average[2],
            self.kernel,
            self.clocksource
        )
    }
}

/// The load averages at this moment.
pub fn load_average() -> [f64; 3] {
    parse_loadavg(&std::fs::read_to_string("/proc/loadavg").unwrap_or_default()).unwrap_or([0.0; 3])
}

fn parse_cpu_model(cpuinfo: &str) -> Option<String> {
    cpuinfo.lines().find_map(|l| {
        let (k, v) = l.split_once(':')?;
        (k.trim() == "model name").then(|| v.trim().to_owned())
    })
}

fn parse_loadavg(s: &str) -> Option<[f64; 3]> {
    let mut it = s.split_whitespace().map(str::parse::<f64>);
    Some([it.next()?.ok()?, it.next()?.ok()?, it.next()?.ok()?])
}

fn rt_allowed() -> bool {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: `lim` is a valid, writable rlimit.
    let ok = unsafe { libc::getrlimit(libc::RLIMIT_RTPRIO, &mut lim) } == 0;
    // SAFETY: geteuid has no preconditions.
    ok && (lim.rlim_cur > 0 || unsafe { libc::geteuid() } == 0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_proc_files() {
        let info = "processor\t: 0\nvendor_id\t: GenuineIntel\nmodel name\t: Intel(R) Xeon(R) CPU @ 2.20GHz\n\nprocessor\t: 1\nmodel name\t: other\n";
        assert_eq!(
            parse_cpu_model(info).as_deref(),
            Some("Intel(R) Xeon(R) CPU @ 2.20GHz")
        );
        assert_eq!(parse_cpu_model("flags : fpu\n"), None);
        assert_eq!(
            parse_loadavg("1.99 2.69 2.72 3/412 12345\n"),
            Some([1.99, 2.69, 2.72])
        );
        assert_eq!(parse_loadavg("1.0 x"), None);
        assert_eq!(parse_loadavg(""), None);
    }

    #[test]
    fn collects_this_machine() {
        let m = MachineInfo::collect();
        assert!(m.cores_online >= 1);
        assert!(m.cores_allowed >= 1 && m.cores_allowed <= m.cores_online.max(m.cores_allowed));
        assert!(m.load_average.iter().all(|l| l.is_finite() && *l >= 0.0));
        assert!(m.summary().contains("load average"));
    }
}
