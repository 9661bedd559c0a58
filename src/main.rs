//! `musclepat` command line: thin wrappers over the library (the commands are in `cli/`).

mod cli;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc; // keeps freed pages: no page-fault storms on large forwards

fn main() -> anyhow::Result<()> {
    // `musclepat ... | head` ends quietly, as Unix tools do, instead of panicking on EPIPE.
    sigpipe::reset();
    musclepat::init_threads();
    cli::run()
}
