//! Names of the science's enums in configurations, on the command line and in storage:
//! [`named_enum!`] gives an enum its `ALL` list, `name()`, `Display` and `FromStr` from one
//! table, so no other code maps variants to strings by hand.

/// Implements `ALL`, `name()`, `Display` and `FromStr` for a fieldless enum from one list of
/// `Variant => "name"` pairs; `what` names the enum in the error of an unknown name.
#[macro_export]
macro_rules! named_enum {
    ($ty:ident, $what:literal, { $($variant:ident => $name:literal),+ $(,)? }) => {
        impl $ty {
            /// Every value.
            pub const ALL: [$ty; [$($name),+].len()] = [$($ty::$variant),+];

            /// The name in configurations, on the command line and in storage.
            pub fn name(self) -> &'static str {
                match self {
                    $($ty::$variant => $name),+
                }
            }
        }

        impl ::std::fmt::Display for $ty {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl ::std::str::FromStr for $ty {
            type Err = String;

            fn from_str(s: &str) -> Result<$ty, String> {
                $ty::ALL.into_iter().find(|v| v.name() == s).ok_or_else(|| {
                    format!(
                        "unknown {} `{s}` (expected {})",
                        $what,
                        $crate::names::alternatives(&[$($name),+])
                    )
                })
            }
        }
    };
}

/// `a`, `a or b`, `a, b or c`: the names an error lists.
pub fn alternatives(names: &[&str]) -> String {
    match names {
        [] => String::new(),
        [one] => one.to_string(),
        [rest @ .., last] => format!("{} or {last}", rest.join(", ")),
    }
}

#[cfg(test)]
mod tests {
    use crate::develop::QueryMechanism;
    use crate::evolve::{BodyMode, Survivors, System};
    use crate::scene::CollisionShapes;

    fn round_trip<T>(all: &[T])
    where
        T: Copy
            + PartialEq
            + std::fmt::Debug
            + std::fmt::Display
            + std::str::FromStr<Err = String>
            + serde::Serialize,
    {
        for v in all {
            let name = v.to_string();
            assert_eq!(name.parse::<T>().unwrap(), *v);
            // The serde name is the same name.
            assert_eq!(serde_json::to_string(v).unwrap(), format!("\"{name}\""));
        }
    }

    #[test]
    fn names_round_trip_and_match_serde() {
        round_trip(&QueryMechanism::ALL);
        round_trip(&System::ALL);
        round_trip(&BodyMode::ALL);
        round_trip(&CollisionShapes::ALL);
        round_trip(&Survivors::ALL);
        assert_eq!(super::alternatives(&["a", "b", "c"]), "a, b or c");
        let e = "lamarck".parse::<System>().unwrap_err();
        assert_eq!(
            e,
            "unknown evolution system `lamarck` (expected lamarckian or darwinian)"
        );
    }
}
