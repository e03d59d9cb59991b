//! `tag_rs._tag_rs`, the compiled half of the `tag_rs` Python package (`python/`): the GP teacher of eqs. 13–14,
//! the guided policy of eq. 16 with the advice box of eq. 15, the reward shaping of eq. 24, sparse-reach and the
//! delayed-reward wrapper, and demonstration files. Every class calls the Rust crates (`tag-gp`, `tag-policy`,
//! `tag-envs`); nothing of their logic is written again here. What this crate adds is the boundary: arrays in and
//! out, and each Rust error turned into a Python exception carrying the Rust message (`ValueError` for bad input,
//! `OSError` for files), so that no input can crash the interpreter.

use numpy::{PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;

mod demos;
mod env;
mod guided;
mod teacher;

/// The compiled module; `tag_rs/__init__.py` re-exports it.
#[pymodule]
fn _tag_rs(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<teacher::GpTeacher>()?;
    m.add_class::<guided::GuidedPolicy>()?;
    m.add_class::<env::RustEnv>()?;
    m.add_function(wrap_pyfunction!(guided::shaped_reward, m)?)?;
    m.add_function(wrap_pyfunction!(env::delayed_mujoco_tasks, m)?)?;
    m.add_function(wrap_pyfunction!(demos::load_demonstrations, m)?)?;
    m.add_function(wrap_pyfunction!(demos::save_demonstrations, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_for_tests, m)?)?;
    Ok(())
}

/// Panics inside [`guard`], as a bug would: the tests check that Python sees a `RuntimeError`. Not part of the
/// API (underscored, not re-exported by `tag_rs`).
#[pyfunction]
fn _panic_for_tests() -> PyResult<()> {
    guard(|| panic!("a deliberate panic"))
}

/// A 1-D `float64` NumPy array handed to Python.
pub(crate) type Arr1<'py> = Bound<'py, numpy::PyArray1<f64>>;
/// A 2-D `float64` NumPy array handed to Python.
pub(crate) type Arr2<'py> = Bound<'py, numpy::PyArray2<f64>>;

/// `data` (row-major, `rows × cols`) as a 2-D NumPy array.
pub(crate) fn array2(
    py: Python<'_>,
    data: Vec<f64>,
    rows: usize,
    cols: usize,
) -> PyResult<Arr2<'_>> {
    use numpy::IntoPyArray;
    data.into_pyarray(py)
        .reshape([rows, cols])
        .map_err(value_error)
}

/// Runs an entry point's body, turning a panic (a bug in tag-rs: bad input is a `ValueError` before any work)
/// into Python's `RuntimeError` with the panic's message, so that `except Exception` catches it; PyO3's own
/// `PanicException` derives from `BaseException`, which it does not.
pub(crate) fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => {
            let msg = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "(no message)".into());
            Err(pyo3::exceptions::PyRuntimeError::new_err(format!(
                "internal error in tag_rs, a bug: please report it with this message: {msg}"
            )))
        }
    }
}

/// A whole-number argument `name` as `T`: a Python int outside `T`'s range (a negative count, a seed past
/// 2⁶⁴) is a `ValueError` naming the argument, as numpy's are, rather than PyO3's `OverflowError`; another type
/// stays PyO3's `TypeError`.
pub(crate) fn whole<'py, T>(v: &Bound<'py, PyAny>, name: &str) -> PyResult<T>
where
    T: for<'a> pyo3::FromPyObject<'a, 'py, Error = PyErr> + num_bounds::Bounds,
{
    v.extract::<T>().map_err(|e| {
        if v.is_instance_of::<pyo3::types::PyInt>() {
            value_error(format!(
                "{name} = {v}: out of range; give a whole number from {} to {}",
                T::LOW,
                T::HIGH
            ))
        } else {
            e
        }
    })
}

/// The range [`whole`] names in its message.
pub(crate) mod num_bounds {
    /// A whole-number type's least and greatest values.
    pub trait Bounds {
        /// The least value.
        const LOW: u128;
        /// The greatest value.
        const HIGH: u128;
    }
    impl Bounds for u32 {
        const LOW: u128 = 0;
        const HIGH: u128 = u32::MAX as u128;
    }
    impl Bounds for u64 {
        const LOW: u128 = 0;
        const HIGH: u128 = u64::MAX as u128;
    }
    impl Bounds for usize {
        const LOW: u128 = 0;
        const HIGH: u128 = usize::MAX as u128;
    }
}

/// A library error as Python's `ValueError`, with the library's message (which says what to change).
pub(crate) fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A file error as Python's `OSError`.
pub(crate) fn os_error(e: impl std::fmt::Display) -> PyErr {
    PyOSError::new_err(e.to_string())
}

/// A finite `f64` matrix read from any array-like `obj` (a NumPy array of any float or int dtype, a list of
/// lists): its rows, row-major. A 1-D input is one row when `rows_of_1d` (one state), else an error. The error
/// names `name` and says what shape was expected.
pub(crate) fn matrix(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    name: &str,
    cols: Option<usize>,
) -> PyResult<(Vec<f64>, usize, usize)> {
    let arr = as_f64_array(py, obj, name)?;
    let shape = arr.shape().to_vec();
    let (rows, width) = match shape.as_slice() {
        [r, c] => (*r, *c),
        _ => {
            return Err(PyValueError::new_err(format!(
                "{name}: expected a 2-D array (rows × {}), got shape {shape:?}",
                cols.map_or("columns".to_string(), |c| c.to_string())
            )));
        }
    };
    if let Some(c) = cols
        && width != c
    {
        return Err(PyValueError::new_err(format!(
            "{name}: expected {c} columns, got shape {shape:?}"
        )));
    }
    let data = finite_values(&arr, name)?;
    Ok((data, rows, width))
}

/// A finite `f64` vector from any array-like `obj`, of length `len` when given; the error names `name`.
pub(crate) fn vector(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    name: &str,
    len: Option<usize>,
) -> PyResult<Vec<f64>> {
    let arr = as_f64_array(py, obj, name)?;
    let shape = arr.shape().to_vec();
    if shape.len() != 1 {
        return Err(PyValueError::new_err(format!(
            "{name}: expected a 1-D array{}, got shape {shape:?}",
            len.map_or(String::new(), |n| format!(" of length {n}"))
        )));
    }
    if let Some(n) = len
        && shape[0] != n
    {
        return Err(PyValueError::new_err(format!(
            "{name}: expected length {n}, got shape {shape:?}"
        )));
    }
    finite_values(&arr, name)
}

fn as_f64_array<'py>(
    py: Python<'py>,
    obj: &Bound<'py, PyAny>,
    name: &str,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let np = py.import("numpy")?;
    let arr = np
        .call_method1("ascontiguousarray", (obj, "float64"))
        .map_err(|e| PyValueError::new_err(format!("{name}: not a numeric array ({e})")))?;
    arr.cast_into::<PyArrayDyn<f64>>()
        .map_err(|e| PyValueError::new_err(format!("{name}: not a numeric array ({e})")))
}

fn finite_values(arr: &Bound<'_, PyArrayDyn<f64>>, name: &str) -> PyResult<Vec<f64>> {
    let ro = arr.readonly();
    let data: Vec<f64> = ro.as_array().iter().copied().collect();
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name}: element {i} (row-major) is {}; every value must be finite",
            data[i]
        )));
    }
    Ok(data)
}
