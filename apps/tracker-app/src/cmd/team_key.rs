//! `tracker-app team-key`: a random team radio key, written owner-only or printed.

use std::path::PathBuf;

use super::Failure;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Where to write the key (refused if it exists); default: print it.
    #[arg(long, value_name = "FILE")]
    pub output: Option<PathBuf>,
}

/// A team key from the operating system's random source, written or printed.
pub fn run(args: &Args) -> Result<(), Failure> {
    use std::io::{Read as _, Write as _};
    let mut bytes = [0u8; 16];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut random| random.read_exact(&mut bytes))
        .map_err(|e| Failure::Runtime(anyhow::anyhow!("cannot read /dev/urandom: {e}")))?;
    let key = tracker_core::radio::TeamKey::from_bytes(bytes).to_hex();
    let Some(path) = &args.output else {
        println!("{key}");
        return Ok(());
    };
    use std::os::unix::fs::OpenOptionsExt as _;
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .map_err(|e| Failure::BadInput(anyhow::anyhow!("cannot create {}: {e}", path.display())))?;
    writeln!(file, "{key}")
        .map_err(|e| Failure::Runtime(anyhow::anyhow!("writing {}: {e}", path.display())))?;
    eprintln!(
        "wrote a team radio key to {} (owner-only); give every robot of the team the same file",
        path.display()
    );
    Ok(())
}
