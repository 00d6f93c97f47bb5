//! Integration tests of the core against the oracle and the goldens (one binary).
mod goldens;
mod properties;
mod strategies;
mod vs_oracle;
