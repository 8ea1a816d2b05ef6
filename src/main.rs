fn main() -> std::process::ExitCode {
    // Die quietly on a closed pipe (`scizor-convert info x --json | head`), as Unix tools do,
    // instead of panicking on the failed write.
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts; no handler is involved.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // SVT-AV1 prints a banner per encoder to stderr unless told otherwise; keep errors only
    // (a user's own SVT_LOG wins). Set before any thread starts.
    if std::env::var_os("SVT_LOG").is_none() {
        std::env::set_var("SVT_LOG", "1");
    }
    scizor_convert::cli::main()
}
