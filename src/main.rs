fn main() -> std::process::ExitCode {
    // Die quietly on a closed pipe (`scizor-convert info x --json | head`), as Unix tools do,
    // instead of panicking on the failed write.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    scizor_convert::cli::main()
}
