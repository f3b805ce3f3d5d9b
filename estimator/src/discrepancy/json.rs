//! How the `leg-discrepancy/1` report ([`super::workflow::DiscrepancyReport`]) carries numbers that
//! are not finite.
//!
//! JSON has no NaN or ±∞, and serde_json writes them as `null`. The report keeps plain `f64` in
//! memory, NaN meaning "undefined" (a σ without covariance, a reduction without a gap, a p-value of
//! a constant series), and *every* field of a serialized report type whose type holds an `f64` —
//! `f64`, `Vec<f64>`, `[f64; N]`, `Option<f64>`, `(String, f64)` and nestings of these — is read
//! with `#[serde(deserialize_with = "null_as_nan")]` ([`null_as_nan`]): a `null` where an `f64`
//! is expected reads as NaN (an `Option<f64>` that is `null` stays `None`). Written that way and
//! read back, a report is the one written, except that ±∞ (which the workflow does not produce on
//! purpose) comes back as NaN.
//!
//! Rule for new fields: a field holding an `f64` gets the attribute; the round-trip tests of the
//! report turn every float of a real report into `null` and read it back, so a float field without
//! it fails them.

use serde::{Deserialize, Deserializer, de::DeserializeOwned};

/// A type that can be read from JSON with `null` standing for NaN wherever it holds an `f64`.
pub trait NullAsNan: Sized {
    /// Read `Self`, taking `null` for NaN in its `f64`s.
    fn deserialize_null_as_nan<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error>;
}

/// `T` read through [`NullAsNan`] (lets the containers reuse serde's impls element-wise).
struct Nullable<T>(T);

impl<'de, T: NullAsNan> Deserialize<'de> for Nullable<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        T::deserialize_null_as_nan(d).map(Nullable)
    }
}

impl NullAsNan for f64 {
    fn deserialize_null_as_nan<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

impl<T: NullAsNan> NullAsNan for Vec<T> {
    fn deserialize_null_as_nan<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Vec::<Nullable<T>>::deserialize(d)?
            .into_iter()
            .map(|x| x.0)
            .collect())
    }
}

impl<T: NullAsNan, const N: usize> NullAsNan for [T; N] {
    fn deserialize_null_as_nan<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = Vec::<T>::deserialize_null_as_nan(d)?;
        let n = v.len();
        v.try_into().map_err(|_| {
            serde::de::Error::invalid_length(n, &format!("an array of {N} numbers").as_str())
        })
    }
}

impl<T: NullAsNan> NullAsNan for Option<T> {
    fn deserialize_null_as_nan<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Option::<Nullable<T>>::deserialize(d)?.map(|x| x.0))
    }
}

impl<A: DeserializeOwned, T: NullAsNan> NullAsNan for (A, T) {
    fn deserialize_null_as_nan<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let (a, t) = <(A, Nullable<T>)>::deserialize(d)?;
        Ok((a, t.0))
    }
}

/// `deserialize_with` function of every report field holding an `f64`: reads `null` as NaN
/// (see the module documentation).
pub fn null_as_nan<'de, D: Deserializer<'de>, T: NullAsNan>(d: D) -> Result<T, D::Error> {
    T::deserialize_null_as_nan(d)
}

/// Every float of `v` replaced by `null`, as a writer does with NaN and ±∞; returns how many there
/// were. The round-trip tests of the reports use it to check that every float field reads `null`
/// back (as NaN).
pub fn floats_to_null(v: &mut serde_json::Value) -> usize {
    use serde_json::Value;
    match v {
        Value::Number(n) if n.is_f64() => {
            *v = Value::Null;
            1
        }
        Value::Array(a) => a.iter_mut().map(floats_to_null).sum(),
        Value::Object(o) => o.values_mut().map(floats_to_null).sum(),
        _ => 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Deserialize)]
    struct Sample {
        #[serde(deserialize_with = "null_as_nan")]
        x: f64,
        #[serde(deserialize_with = "null_as_nan")]
        v: Vec<f64>,
        #[serde(deserialize_with = "null_as_nan")]
        a: [f64; 2],
        #[serde(deserialize_with = "null_as_nan")]
        o: Option<f64>,
        #[serde(deserialize_with = "null_as_nan")]
        g: Option<(String, f64)>,
        #[serde(deserialize_with = "null_as_nan")]
        r: Vec<(String, f64)>,
    }

    #[test]
    fn null_reads_as_nan_and_numbers_as_themselves() {
        let s: Sample = serde_json::from_str(
            r#"{"x":null,"v":[1.5,null],"a":[null,2],"o":null,"g":["w",null],"r":[["a",null],["b",0.25]]}"#,
        )
        .expect("reads");
        assert!(s.x.is_nan());
        assert_eq!(s.v[0], 1.5);
        assert!(s.v[1].is_nan());
        assert!(s.a[0].is_nan() && s.a[1] == 2.0);
        assert_eq!(s.o, None);
        assert!(s.g.as_ref().is_some_and(|(n, w)| n == "w" && w.is_nan()));
        assert!(s.r[0].1.is_nan() && s.r[1] == ("b".to_string(), 0.25));
        // NaN written by serde_json is null: what is written reads back.
        assert_eq!(serde_json::to_string(&f64::NAN).expect("writes"), "null");
    }

    #[test]
    fn a_wrong_array_length_or_a_non_number_is_an_error() {
        let e = serde_json::from_str::<Sample>(
            r#"{"x":1,"v":[],"a":[1,2,3],"o":null,"g":null,"r":[]}"#,
        )
        .expect_err("three numbers for two");
        assert!(e.to_string().contains("array of 2"), "{e}");
        serde_json::from_str::<Sample>(r#"{"x":"1","v":[],"a":[1,2],"o":null,"g":null,"r":[]}"#)
            .expect_err("a string is no number");
    }
}
