//! The interchange CSV: lossless round trip, columns found by name, errors that name line and column.

use leg_estimator::interchange::{InterchangeError, InterchangeRow, read_csv, write_csv};

fn rows() -> Vec<InterchangeRow> {
    (0..50)
        .map(|k| {
            let t = k as f64 * 1e-3;
            InterchangeRow::from_values([
                t,
                (t * 7.0).sin() / 3.0,
                0.1 + t,
                -1e-9 * k as f64,
                std::f64::consts::PI / 7.0,
                1.0 / 3.0,
                9.81,
                -0.0,
                1e-300,
                -2.5e17,
                f64::MIN_POSITIVE,
            ])
        })
        .collect()
}

#[test]
fn write_then_read_is_lossless() {
    let r = rows();
    let mut buf = Vec::new();
    write_csv(&mut buf, r.iter()).expect("write");
    let back = read_csv(buf.as_slice(), "mem").expect("read");
    assert_eq!(back, r);
}

#[test]
fn columns_in_any_order_with_extras() {
    let text = "gz,extra,t,tau2,q2_opt,q1_hall,q2_hall,ax,ay,az,gx,gy\n1,x,0.0,2,3,4,5,6,7,8,9,10\n11,y,0.001,2,3,4,5,6,7,8,9,10\n";
    let r = read_csv(text.as_bytes(), "mem").expect("read");
    assert_eq!(r.len(), 2);
    assert_eq!(r[1].gz, 11.0);
    assert_eq!(r[0].tau2, 2.0);
}

#[test]
fn missing_column_is_named() {
    let e = read_csv("t,tau2\n0,1\n".as_bytes(), "s.csv").unwrap_err();
    assert!(matches!(e, InterchangeError::MissingColumn { .. }));
    assert!(
        e.to_string()
            .contains("s.csv: line 1: missing column `q2_opt`"),
        "{e}"
    );
}

#[test]
fn non_number_names_line_and_column() {
    let mut text = String::from("t,tau2,q2_opt,q1_hall,q2_hall,ax,ay,az,gx,gy,gz\n");
    text.push_str("0,0,0,0,0,0,9.81,0,0,0,0\n");
    text.push_str("0.001,0,0,zero,0,0,9.81,0,0,0,0\n");
    let e = read_csv(text.as_bytes(), "s.csv").unwrap_err().to_string();
    assert!(
        e.contains("s.csv: line 3, column 4 (`q1_hall`)") && e.contains("`zero` is not a number"),
        "{e}"
    );
}

#[test]
fn non_increasing_time_names_the_line() {
    let mut text = String::from("t,tau2,q2_opt,q1_hall,q2_hall,ax,ay,az,gx,gy,gz\n");
    text.push_str("0.001,0,0,0,0,0,9.81,0,0,0,0\n");
    text.push_str("0.001,0,0,0,0,0,9.81,0,0,0,0\n");
    let e = read_csv(text.as_bytes(), "s.csv").unwrap_err().to_string();
    assert!(
        e.contains("line 3, column 1 (`t`)") && e.contains("does not increase"),
        "{e}"
    );
}

#[test]
fn short_row_and_empty_file_are_errors() {
    let e = read_csv(
        "t,tau2,q2_opt,q1_hall,q2_hall,ax,ay,az,gx,gy,gz\n0,1,2\n".as_bytes(),
        "s.csv",
    )
    .unwrap_err();
    assert!(e.to_string().contains("line 2, column 4"), "{e}");
    let e = read_csv(
        "t,tau2,q2_opt,q1_hall,q2_hall,ax,ay,az,gx,gy,gz\n".as_bytes(),
        "s.csv",
    )
    .unwrap_err();
    assert!(matches!(e, InterchangeError::Empty { .. }));
}
