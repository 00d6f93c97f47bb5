//! Integration tests of the core against the oracle (one binary).
mod vs_oracle;
