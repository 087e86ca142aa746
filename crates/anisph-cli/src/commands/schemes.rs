//! `anisph schemes`: one line per scheme.

use anisph::scheme::SchemeKind;

/// Prints the schemes.
pub fn run() {
    for k in SchemeKind::ALL {
        let default = if k == SchemeKind::default() {
            " (default)"
        } else {
            ""
        };
        println!("{:<16} {}{}", k.name(), k.summary(), default);
    }
}
