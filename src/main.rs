//! `spt-vcc`: the command line (see [`cli`]); this file only installs the allocator and turns
//! an error into exit status 2.

mod cli;

#[global_allocator]
static ALLOCATOR: spt_vcc::alloc::HugePageAlloc = spt_vcc::alloc::HugePageAlloc;

fn main() {
    if std::env::var_os("SPT_VCC_NO_HUGEPAGES").is_some() {
        spt_vcc::alloc::HUGE_PAGES.store(false, std::sync::atomic::Ordering::Relaxed);
    }
    let result = cli::main();
    spt_vcc::sim::phase_timers::report();
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(2);
    }
}
