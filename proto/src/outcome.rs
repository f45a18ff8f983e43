//! The wire form of a job's outcome (`coevo_common::outcome`): a failure to and from its
//! `v1::Failure` message, an unknown kind refused.

use crate::convert::WireError;
use crate::v1;
use coevo_common::outcome::JobFailure;

/// The wire form of `failure`.
pub fn failure_to_wire(failure: &JobFailure) -> v1::Failure {
    v1::Failure {
        kind: failure.kind.name().to_string(),
        message: failure.message.clone(),
    }
}

/// Reads the wire form of a failure; an unknown kind is refused.
pub fn failure_from_wire(f: &v1::Failure) -> Result<JobFailure, WireError> {
    let kind = f.kind.parse().map_err(|message| WireError::Invalid {
        what: "failure",
        message,
    })?;
    Ok(JobFailure::new(kind, f.message.clone()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use coevo_common::outcome::FailureKind;

    #[test]
    fn failures_survive_the_wire() {
        for kind in FailureKind::ALL {
            let f = JobFailure::new(kind, "the body has 11 modules: over the limit");
            assert_eq!(failure_from_wire(&failure_to_wire(&f)).unwrap(), f);
        }
        let e = failure_from_wire(&v1::Failure {
            kind: "gremlins".into(),
            message: String::new(),
        })
        .unwrap_err();
        assert!(e.to_string().contains("gremlins"), "{e}");
    }
}
