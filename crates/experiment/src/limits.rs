//! Bounds on every size a user can type (issue 14 item 6): a scenario, a `--set` key, a sweep
//! plan. Each is checked before anything is allocated or written, with an error that names the
//! key, the value and the limit, instead of an allocation failure or a stack overflow (an abort
//! with no message).

/// Dotted segments of a `--set` / `--vary` key (the deepest scenario key has 6).
pub const MAX_KEY_SEGMENTS: usize = 32;
/// Characters of a scenario's `name`: it names a folder, and `.NAME.staging-PID` must stay
/// below the 255 bytes of a file name.
pub const MAX_NAME_LEN: usize = 200;
/// Characters of a `--set` / `--vary` key.
pub const MAX_KEY_LEN: usize = 512;
/// Runs of one sweep (grid points × Monte Carlo draws).
pub const MAX_RUNS: usize = 100_000;
/// Points of the experience buffer (`controller.buffer.capacity`): each offer computes
/// singular values of an `N × capacity` matrix.
pub const MAX_BUFFER_CAPACITY: usize = 10_000;
/// Features of a polynomial basis.
pub const MAX_FEATURES: usize = 1_000;
/// Exponent of one variable in a basis monomial.
pub const MAX_EXPONENT: u32 = 64;
/// The largest magnitude of a physical value that is squared or multiplied on the way (funnel
/// bounds, `R`, reference amplitudes): its square stays finite.
pub const MAX_MAGNITUDE: f64 = 1e150;
/// The largest magnitude of a plant (or model) parameter, in SI units: the manipulator's
/// inertia and friction parameters of the paper are of order 0.1 to 10.
pub const MAX_PLANT_PARAMETER: f64 = 1e6;
/// Memory the recorded metrics and trace of one run may take (bytes, estimated).
pub const MAX_RUN_BYTES: f64 = 4.0 * 1024.0 * 1024.0 * 1024.0;

/// Bytes of a scenario file (the largest embedded one is about 10 KiB; a file of many times
/// that is a mistake, and `/dev/zero` would be read until memory runs out).
pub const MAX_SCENARIO_BYTES: u64 = 16 * 1024 * 1024;
/// Bytes of a file a sweep's batch is read back from (`runs.csv` of up to [`MAX_RUNS`] rows of
/// about 300 bytes, a run's `metrics.json` that holds its scenario's text).
pub const MAX_BATCH_FILE_BYTES: u64 = 64 * 1024 * 1024;
/// Threads of the rayon pool (`RAYON_NUM_THREADS` above this is refused: each thread reserves
/// a stack, and 100,000 of them exhausted the machine).
pub const MAX_THREADS: usize = 1024;

/// `n` bytes in MiB for messages.
fn mib(n: u64) -> String {
    #[allow(clippy::cast_precision_loss)]
    let m = n as f64 / (1024.0 * 1024.0);
    format!("{m:.1} MiB")
}

/// What a path that is not a regular file is, for messages.
fn kind_of(t: std::fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return "a FIFO (named pipe)";
        }
        if t.is_char_device() {
            return "a character device";
        }
        if t.is_block_device() {
            return "a block device";
        }
        if t.is_socket() {
            return "a socket";
        }
    }
    if t.is_dir() {
        "a folder"
    } else {
        "not a regular file"
    }
}

/// The message of an error of opening or inspecting a file, with the OS's terms made plain
/// (`ELOOP` is "a symbolic link loop").
#[must_use]
pub fn io_message(e: &std::io::Error) -> String {
    #[cfg(unix)]
    if e.raw_os_error() == Some(libc::ELOOP) {
        return "a symbolic link loop (too many levels of symbolic links)".into();
    }
    if e.kind() == std::io::ErrorKind::NotFound {
        return "no such file".into();
    }
    e.to_string()
}

/// Reads the UTF-8 text of the regular file at `path`, at most `limit` bytes. A FIFO, a device,
/// a socket or a folder is refused before it is opened (a FIFO with no writer would block the
/// read forever, `/dev/zero` never ends), and again after the open (which does not block:
/// `O_NONBLOCK`), against a swap in between; a file larger than `limit` is refused with its
/// size and the limit, also when it grows while it is read.
///
/// # Errors
/// A message (without the path) saying what the path is or why it cannot be read.
pub fn read_text(path: &std::path::Path, limit: u64) -> Result<String, String> {
    let meta = std::fs::metadata(path).map_err(|e| io_message(&e))?;
    if !meta.is_file() {
        return Err(format!(
            "is {}, not a regular file",
            kind_of(meta.file_type())
        ));
    }
    let mut options = std::fs::OpenOptions::new();
    options.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(libc::O_NONBLOCK);
    }
    let file = options.open(path).map_err(|e| io_message(&e))?;
    let meta = file.metadata().map_err(|e| io_message(&e))?;
    if !meta.is_file() {
        return Err(format!(
            "is {}, not a regular file",
            kind_of(meta.file_type())
        ));
    }
    let too_big = |n: u64| {
        format!(
            "is {} ({n} bytes); the limit is {} ({limit} bytes)",
            mib(n),
            mib(limit)
        )
    };
    if meta.len() > limit {
        return Err(too_big(meta.len()));
    }
    read_limited(file, limit).map_err(|e| match e {
        Limited::TooBig(n) => too_big(n),
        Limited::Io(m) => m,
    })
}

/// Why [`read_limited`] failed.
#[derive(Debug)]
pub enum Limited {
    /// More than the limit: at least this many bytes.
    TooBig(u64),
    /// An I/O error or text that is not UTF-8.
    Io(String),
}

/// Reads at most `limit` bytes of UTF-8 text from `r` (a file, standard input).
///
/// # Errors
/// [`Limited::TooBig`] with the bytes read when there is more, else the I/O or UTF-8 error.
pub fn read_limited(r: impl std::io::Read, limit: u64) -> Result<String, Limited> {
    use std::io::Read;
    let mut bytes = Vec::new();
    r.take(limit.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|e| Limited::Io(io_message(&e)))?;
    let n = bytes.len() as u64;
    if n > limit {
        return Err(Limited::TooBig(n));
    }
    String::from_utf8(bytes).map_err(|e| {
        Limited::Io(format!(
            "is not UTF-8 text (byte {} is invalid)",
            e.utf8_error().valid_up_to() + 1
        ))
    })
}

/// The number of threads for rayon's pool: `RAYON_NUM_THREADS` when it is set (a positive
/// integer up to [`MAX_THREADS`]), else the machine's parallelism (rayon's own default).
///
/// # Errors
/// A message naming the variable, its value and the limit.
pub fn thread_count(var: Option<&str>) -> Result<usize, String> {
    let Some(v) = var else {
        return Ok(std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get));
    };
    match v.trim().parse::<usize>() {
        // rayon reads 0 as "the default".
        Ok(0) => Ok(std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)),
        Ok(n) if n <= MAX_THREADS => Ok(n),
        Ok(n) => Err(format!(
            "RAYON_NUM_THREADS={n}: the limit is {MAX_THREADS} threads"
        )),
        Err(_) => Err(format!(
            "RAYON_NUM_THREADS=`{v:.40}` is not a number of threads (1..={MAX_THREADS})"
        )),
    }
}

/// Builds rayon's global pool with [`thread_count`] threads of `RAYON_NUM_THREADS` (rayon
/// would start as many as the variable asks). A pool built before is left as it is.
///
/// # Errors
/// A message naming the variable when its value is refused.
pub fn init_thread_pool() -> Result<usize, String> {
    let var = std::env::var_os("RAYON_NUM_THREADS");
    let text = var.as_ref().map(|v| v.to_string_lossy().into_owned());
    let n = thread_count(text.as_deref())?;
    // Err only when a global pool exists already: it stays.
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global();
    Ok(rayon::current_num_threads())
}

/// Checks a `--set` / `--vary` key's size.
///
/// # Errors
/// A message naming the limit.
pub fn check_key(key: &str) -> Result<(), String> {
    if key.len() > MAX_KEY_LEN {
        return Err(format!(
            "the key is {} characters long; the limit is {MAX_KEY_LEN}",
            key.len()
        ));
    }
    let segments = key.split('.').count();
    if segments > MAX_KEY_SEGMENTS {
        return Err(format!(
            "the key has {segments} dotted segments; the limit is {MAX_KEY_SEGMENTS}"
        ));
    }
    Ok(())
}

/// Estimated bytes the simulator records for a run of `steps` steps, `rows` trace rows and
/// `n_w` weights: per step time, `|e|²`, `|Ẇ|` and `W` (the metrics of SPEC §7 use every
/// step); per row the trace's vectors.
#[must_use]
pub fn run_bytes(steps: f64, rows: f64, n_w: usize) -> f64 {
    #[allow(clippy::cast_precision_loss)]
    let n_w = n_w as f64;
    steps * 8.0 * (3.0 + n_w) + rows * (8.0 * (24.0 + n_w) + 6.0 * 24.0)
}

/// The number of runs of a sweep: the product of the `--vary` counts times the Monte Carlo
/// draws per point.
///
/// # Errors
/// A message naming the limit, also when the product overflows.
pub fn check_runs(counts: &[usize], per_point: usize) -> Result<usize, String> {
    let total = counts
        .iter()
        .try_fold(per_point, |acc, &n| acc.checked_mul(n))
        .filter(|t| *t <= MAX_RUNS);
    total.ok_or_else(|| {
        let shown: Vec<String> = counts
            .iter()
            .chain(std::iter::once(&per_point))
            .map(ToString::to_string)
            .collect();
        format!(
            "the sweep has {} runs (--vary counts x --monte-carlo draws); the limit is {MAX_RUNS} (vary fewer values, or split the study with --emit and a batch engine)",
            shown.join(" x ")
        )
    })
}
