//! NVRTC: kernels/stages.cu compiled for the device's own architecture as one build (precision
//! and size class), FMA contraction off so that results match the host build bit for bit, and
//! cached on disk (src/backend/ptx_cache.rs). Needs libnvrtc, not a GPU (CI compiles here).

use cudarc::nvrtc::{compile_ptx_with_opts, CompileOptions, Ptx};

use super::ptx_cache::{self, CacheOutcome};
use crate::error::{Error, Result};
use crate::kernel::{kernel_source, PrecisionKind, RSA_MAX_DISKS};

pub(super) const NVRTC_MISSING: &str =
    "libnvrtc (CUDA runtime compiler) was not found; add /usr/local/cuda/lib64 to LD_LIBRARY_PATH";

/// Is libnvrtc loadable? (checked before anything calls into it: cudarc panics otherwise)
pub fn nvrtc_present() -> bool {
    // SAFETY: only tries to dlopen the library.
    unsafe { cudarc::nvrtc::sys::is_culib_present() }
}

/// One build of the kernels: the precision, and the disks the per-thread arrays of stage E
/// hold (RSA_LOCAL_DISKS, kernels/rsa.h): a size class of at least the shape's disks, since
/// arrays for 64 disks make a 2.6 KB stack frame per thread, reserved for every thread the
/// device can hold (192 bytes for the class of 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Build {
    pub precision: PrecisionKind,
    pub local_disks: u32,
}

impl Build {
    /// The build for a shape of `disk_count` disks: the smallest class that holds them.
    pub fn new(precision: PrecisionKind, disk_count: u32) -> Build {
        let local_disks = [4, 16, RSA_MAX_DISKS]
            .into_iter()
            .find(|&class| disk_count <= class)
            .unwrap_or(RSA_MAX_DISKS);
        Build {
            precision,
            local_disks,
        }
    }

    /// The NVRTC options that select it (beside the architecture and --fmad=false): the single
    /// build defines RSA_SINGLE (kernels/rsa.h); then the defines of [`EXTRA_DEFINES`].
    fn options(&self, extra: &str) -> Result<Vec<String>> {
        let mut options = vec![format!("-DRSA_LOCAL_DISKS={}", self.local_disks)];
        if self.precision == PrecisionKind::F32 {
            options.push("-DRSA_SINGLE".to_string());
        }
        options.extend(extra_defines(extra)?);
        Ok(options)
    }
}

/// Defines added to every GPU build, `NAME` or `NAME=VALUE` separated by spaces (say
/// `RSA_MIN_BLOCKS=2`, kernels/stages.cu): so that one binary times a variant of the kernels
/// against the default on one GPU, as `POLYRSA_LANES` does for the lanes. An experiment's knob;
/// the packings are those of the default build only where the variant changes no rule.
pub const EXTRA_DEFINES: &str = "POLYRSA_NVRTC_DEFINES";

/// The `-D` options of a [`EXTRA_DEFINES`] value; an error names the variable and the entry.
fn extra_defines(value: &str) -> Result<Vec<String>> {
    let word = |w: &str| {
        !w.is_empty()
            && w.chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '.')
    };
    value
        .split_whitespace()
        .map(|entry| {
            let (name, tail) = entry.split_once('=').unwrap_or((entry, ""));
            let name_ok = word(name) && !name.starts_with(|c: char| c.is_ascii_digit());
            if name_ok && !name.contains('.') && (!entry.contains('=') || word(tail)) {
                Ok(format!("-D{entry}"))
            } else {
                Err(Error::Failed(format!(
                    "{EXTRA_DEFINES}: \"{entry}\" is not NAME or NAME=VALUE (letters, digits, _)"
                )))
            }
        })
        .collect()
}

/// The value of [`EXTRA_DEFINES`] ("" when unset).
fn extra_from_environment() -> String {
    std::env::var(EXTRA_DEFINES).unwrap_or_default()
}

/// kernels/stages.cu compiled by NVRTC for `arch` (e.g. "compute_90") as `build`, FMA
/// contraction off so that results match the host build bit for bit. Needs libnvrtc, not a GPU.
pub fn compile_kernels(arch: &'static str, build: Build) -> Result<Ptx> {
    compile_kernels_with(arch, build, &extra_from_environment())
}

/// [`compile_kernels`] with `extra` in place of [`EXTRA_DEFINES`]'s value.
pub fn compile_kernels_with(arch: &'static str, build: Build, extra: &str) -> Result<Ptx> {
    if !nvrtc_present() {
        return Err(Error::Failed(NVRTC_MISSING.into()));
    }
    let options = CompileOptions {
        arch: Some(arch),
        fmad: Some(false),
        name: Some("stages.cu".into()),
        options: build.options(extra)?,
        ..Default::default()
    };
    compile_ptx_with_opts(kernel_source(), options).map_err(|e| {
        let what = format!(
            "NVRTC could not compile kernels/stages.cu ({})",
            build.precision.name()
        );
        Error::device(what, e)
    })
}

/// The kernels for `arch` in `precision`, from the on-disk cache when a sound entry exists for
/// exactly this source, these options, this architecture and this polyrsa (a damaged entry is
/// rebuilt).
pub(super) fn cached_kernels(arch: &'static str, build: Build) -> Result<Ptx> {
    let source = kernel_source();
    let dir = ptx_cache::default_dir();
    let extra = extra_from_environment();
    let options = build.options(&extra)?.join(" ");
    let key = [
        source.as_str(),
        "--fmad=false",
        options.as_str(),
        arch,
        env!("CARGO_PKG_VERSION"),
    ];
    let (ptx, outcome) = ptx_cache::cached_ptx(dir.as_deref(), &key, || {
        compile_kernels_with(arch, build, &extra).map(|ptx| ptx.to_src())
    })?;
    if outcome == CacheOutcome::Uncached {
        if let Some(dir) = dir {
            crate::tell!(
                "warning: could not cache the compiled kernels in {} (set POLYRSA_CACHE_DIR to \
                 a writable folder, or to \"\" to stop trying)",
                dir.display()
            );
        }
    }
    Ok(Ptx::from_src(ptx))
}
