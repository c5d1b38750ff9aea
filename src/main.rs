//! The `rummage` command: one binary for every user-facing job.

fn main() -> std::process::ExitCode {
    cpu::require_build_features();
    rummage::cli::run()
}

/// The start-up check of a binary built for x86-64-v3 (`.cargo/config.toml`):
/// on a CPU without those instructions it would die of an illegal
/// instruction somewhere; instead it says what is missing and how to build
/// for that CPU. The check itself uses only integer instructions (CPUID and
/// bit tests) and writes static strings through the standard library
/// (compiled for baseline x86-64), so it runs on any x86-64 CPU (checked
/// under `qemu-x86_64 -cpu Westmere`).
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
mod cpu {
    use std::arch::x86_64::{__cpuid, __cpuid_count};
    use std::io::Write;

    /// Where CPUID reports one feature the x86-64-v3 level adds to baseline
    /// x86-64. Masks and flags are constants, so that the check needs no
    /// shift (the compiler would use BMI2's for it).
    struct Needed {
        leaf: u32,
        /// In EBX (else ECX).
        in_ebx: bool,
        /// The feature's bit in that register.
        mask: u32,
        /// Its bit in the check's own set of missing features.
        flag: u32,
        name: &'static str,
    }

    const fn needed(leaf: u32, in_ebx: bool, bit: u32, k: u32, name: &'static str) -> Needed {
        Needed {
            leaf,
            in_ebx,
            mask: 1 << bit,
            flag: 1 << k,
            name,
        }
    }

    const NEEDED: [Needed; 14] = [
        needed(1, false, 0, 0, "sse3"),
        needed(1, false, 9, 1, "ssse3"),
        needed(1, false, 12, 2, "fma"),
        needed(1, false, 13, 3, "cx16"),
        needed(1, false, 19, 4, "sse4.1"),
        needed(1, false, 20, 5, "sse4.2"),
        needed(1, false, 22, 6, "movbe"),
        needed(1, false, 23, 7, "popcnt"),
        needed(1, false, 28, 8, "avx"),
        needed(1, false, 29, 9, "f16c"),
        needed(7, true, 3, 10, "bmi1"),
        needed(7, true, 5, 11, "avx2"),
        needed(7, true, 8, 12, "bmi2"),
        needed(0x8000_0001, false, 5, 13, "lzcnt"),
    ];

    /// Exits with status 2 and a message when this CPU lacks an instruction
    /// set the build uses, or XSAVE is not enabled (OSXSAVE: the OS keeps
    /// the AVX registers with it).
    #[inline(never)]
    pub fn require_build_features() {
        let mut missing = 0u32;
        let max_leaf = __cpuid(0).eax;
        let max_ext = __cpuid(0x8000_0000).eax;
        for n in &NEEDED {
            let top = if n.leaf >= 0x8000_0000 {
                max_ext
            } else {
                max_leaf
            };
            let word = if n.leaf > top {
                0
            } else if n.in_ebx {
                __cpuid_count(n.leaf, 0).ebx
            } else {
                __cpuid_count(n.leaf, 0).ecx
            };
            if word & n.mask == 0 {
                missing |= n.flag;
            }
        }
        // The OS has enabled XSAVE, which it needs to keep the AVX registers.
        let os_avx = __cpuid(1).ecx & 0x0800_0000 != 0;
        if missing == 0 && os_avx {
            return;
        }
        let mut err = std::io::stderr().lock();
        let _ = err.write_all(
            b"error: this rummage binary was built for x86-64-v3 (see .cargo/config.toml), \
              which this CPU does not offer; missing:",
        );
        for n in &NEEDED {
            if missing & n.flag != 0 {
                let _ = err.write_all(b" ");
                let _ = err.write_all(n.name.as_bytes());
            }
        }
        if !os_avx {
            let _ = err.write_all(b" osxsave");
        }
        let _ = err
            .write_all(b"\nrebuild it for any x86-64 CPU with: RUSTFLAGS= cargo build --release\n");
        let _ = err.flush();
        std::process::exit(2);
    }
}

/// Other builds use only what their target guarantees: nothing to check.
#[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
mod cpu {
    /// Nothing to check.
    pub fn require_build_features() {}
}
