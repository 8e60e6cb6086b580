//! The one-hot MLP op: its forward over every input row and its backward written out,
//! calling the GEMM kernel Burn's flex backend uses, into buffers of our own.
//!
//! Why an op of our own: at these sizes (a few hundred rows, 256 wide) a chain of stock Burn
//! ops costs about as much in allocation, zeroing, copies and graph nodes as in arithmetic.
//! Here the whole network is one autodiff node; each layer is one product into an
//! uninitialised buffer and one pass for bias and ReLU, the first layer is a row lookup (a
//! one-hot input times a matrix), and the backward pass runs only on the rows whose loss
//! gradient is non-zero (cells no sample of the batch visited add exactly nothing). The math
//! is Burn's `Linear`/`Relu` chain; tests hold the op's outputs and gradients to Burn's
//! autodiff of that chain.
//!
//! Layout: every matrix is row-major; a layer's weight is `[fan_in, fan_out]` (Burn's
//! `Linear`), and `x·W + b` maps a row of width fan_in to one of width fan_out.

use std::borrow::Cow;
use std::sync::Arc;

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops};
use burn::backend::tensor::FloatTensor;

use super::{HostBackend, OneHotRows};

/// One fully connected layer's parameters, borrowed from host memory.
#[derive(Clone, Copy, Debug)]
pub struct Layer<'a> {
    pub weight: &'a [f32],
    pub bias: &'a [f32],
    pub fan_in: usize,
    pub fan_out: usize,
}

/// The outputs of every layer on every row: ReLU'd for the hidden layers, raw for the last.
#[derive(Clone, Debug)]
pub struct Activations {
    pub hidden: Vec<Vec<f32>>,
    pub output: Vec<f32>,
}

/// The gradient of one layer's weight and bias.
#[derive(Clone, Debug)]
pub struct LayerGrad {
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
}

/// A matrix operand over a slice: element (r, c) is `data[r·row_stride + c·col_stride]`, so a
/// transpose is the same slice with the strides swapped.
#[derive(Clone, Copy)]
struct View<'a> {
    data: &'a [f32],
    rows: usize,
    cols: usize,
    row_stride: usize,
    col_stride: usize,
}

impl<'a> View<'a> {
    fn row_major(data: &'a [f32], rows: usize, cols: usize) -> Self {
        View {
            data,
            rows,
            cols,
            row_stride: cols,
            col_stride: 1,
        }
    }

    fn transposed(self) -> Self {
        View {
            rows: self.cols,
            cols: self.rows,
            row_stride: self.col_stride,
            col_stride: self.row_stride,
            ..self
        }
    }

    /// Whether every element lies inside the slice.
    fn in_bounds(&self) -> bool {
        self.rows == 0
            || self.cols == 0
            || (self.rows - 1) * self.row_stride + (self.cols - 1) * self.col_stride < self.data.len()
    }
}

/// `a·b` into a fresh row-major `[a.rows, b.cols]` buffer.
fn matmul(a: View, b: View) -> Vec<f32> {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    assert!(
        a.in_bounds() && b.in_bounds() && b.rows == k,
        "matmul: shapes [{m}, {k}]·[{}, {n}]",
        b.rows
    );
    if m == 0 || n == 0 || k == 0 {
        return vec![0.0; m * n];
    }
    let mut dst: Vec<f32> = Vec::with_capacity(m * n);
    // SAFETY: the assert above keeps every element gemm reads (a: m×k, b: k×n, at their
    // strides) inside its slice. dst has room for m×n row-major elements; with `read_dst`
    // false gemm computes dst := a·b without reading dst, writing all m×n of them, so the
    // length is set only after every element is initialised (no zeroing pass needed).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            false,
            a.data.as_ptr(),
            a.col_stride as isize,
            a.row_stride as isize,
            b.data.as_ptr(),
            b.col_stride as isize,
            b.row_stride as isize,
            0.0,
            1.0,
            false,
            false,
            false,
            // One thread per product: a run's threads go to its networks, each network's
            // arithmetic stays the same whatever their number.
            gemm::Parallelism::None,
        );
        dst.set_len(m * n);
    }
    dst
}

// The element loops below are written as selects over zipped slices so they vectorize.

/// `y ← y + b` on every row, then max(·, 0) if `relu` (keeping NaN, as Burn's ReLU does).
fn add_bias(y: &mut [f32], bias: &[f32], relu: bool) {
    for row in y.chunks_exact_mut(bias.len()) {
        for (v, b) in row.iter_mut().zip(bias) {
            let x = *v + b;
            *v = if relu && x < 0.0 { 0.0 } else { x };
        }
    }
}

fn add_assign(acc: &mut [f32], x: &[f32]) {
    for (a, b) in acc.iter_mut().zip(x) {
        *a += b;
    }
}

fn weight_row<'a>(layer: &Layer<'a>, input: usize) -> &'a [f32] {
    &layer.weight[input * layer.fan_out..(input + 1) * layer.fan_out]
}

/// The forward pass on every row of `rows`: the first layer is the sum of the active rows of
/// its weight (a one-hot input times a matrix), the others products; then bias and ReLU.
pub fn forward(layers: &[Layer], rows: &OneHotRows) -> Activations {
    let n = rows.len();
    let last = layers.len() - 1;
    let mut outputs: Vec<Vec<f32>> = Vec::with_capacity(layers.len());
    for (l, layer) in layers.iter().enumerate() {
        let w = layer.fan_out;
        let mut y = match outputs.last() {
            // x·W for one-hot x: W[a₀] + W[a₁] + …, summed in the order Burn's lookup sums them.
            None => {
                let mut y = Vec::with_capacity(n * w);
                for active in rows.active.chunks_exact(rows.per_row) {
                    y.extend_from_slice(weight_row(layer, active[0]));
                    let start = y.len() - w;
                    let row = &mut y[start..];
                    for &a in &active[1..] {
                        add_assign(row, weight_row(layer, a));
                    }
                }
                y
            }
            Some(x) => matmul(
                View::row_major(x, n, layer.fan_in),
                View::row_major(layer.weight, layer.fan_in, w),
            ),
        };
        add_bias(&mut y, layer.bias, l < last);
        outputs.push(y);
    }
    let output = outputs.pop().expect("a network has at least one layer");
    Activations {
        hidden: outputs,
        output,
    }
}

/// The transpose `[cols, rows]` of a row-major `[rows, cols]` matrix.
fn transpose(x: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    assert_eq!(x.len(), rows * cols, "transpose: shape");
    let mut out = Vec::with_capacity(rows * cols);
    for c in 0..cols {
        out.extend((0..rows).map(|r| x[r * cols + c]));
    }
    out
}

/// The rows `live` of a row-major matrix of width `w`.
fn gather(x: &[f32], w: usize, live: &[usize]) -> Vec<f32> {
    let mut out = Vec::with_capacity(live.len() * w);
    for &r in live {
        out.extend_from_slice(&x[r * w..(r + 1) * w]);
    }
    out
}

/// The gradient of every layer's weight and bias given `d_output`, the loss gradient with
/// respect to the outputs (`[rows, d_output]`), at the parameters `forward` ran with.
pub fn backward(layers: &[Layer], rows: &OneHotRows, hidden: &[Vec<f32>], d_output: &[f32]) -> Vec<LayerGrad> {
    let n = rows.len();
    let d_out = layers.last().expect("a network has at least one layer").fan_out;
    assert_eq!(d_output.len(), n * d_out, "backward: d_output shape");
    assert_eq!(
        hidden.len() + 1,
        layers.len(),
        "backward: one activation per hidden layer"
    );
    // Rows with an all-zero output gradient contribute exactly zero to every gradient.
    let live: Vec<usize> = (0..n)
        .filter(|&r| d_output[r * d_out..(r + 1) * d_out].iter().any(|&g| g != 0.0))
        .collect();
    let m = live.len();
    // δ: the loss gradient with respect to the current layer's output, on the live rows.
    let mut delta = gather(d_output, d_out, &live);
    let mut grads: Vec<LayerGrad> = Vec::with_capacity(layers.len());
    for (l, layer) in layers.iter().enumerate().rev() {
        let (fan_in, fan_out) = (layer.fan_in, layer.fan_out);
        let mut bias = vec![0.0f32; fan_out];
        for row in delta.chunks_exact(fan_out) {
            add_assign(&mut bias, row);
        }
        let weight = if l == 0 {
            // The lookup's gradient: each live row's δ scattered onto its active input rows.
            let mut weight = vec![0.0f32; fan_in * fan_out];
            for (&r, d) in live.iter().zip(delta.chunks_exact(fan_out)) {
                for &a in &rows.active[r * rows.per_row..(r + 1) * rows.per_row] {
                    add_assign(&mut weight[a * fan_out..(a + 1) * fan_out], d);
                }
            }
            weight
        } else {
            let below = &hidden[l - 1];
            let input: Cow<[f32]> = if m == n {
                Cow::Borrowed(below)
            } else {
                Cow::Owned(gather(below, fan_in, &live))
            };
            // gemm tiles its output along the output's rows and packs an operand read
            // across its rows element by element. For a narrow layer (the output layer: 8, 2
            // or 1 columns) both products below run several times faster through the layer's
            // small transposes, with the same sums in the same order (map 2, 216 rows:
            // ∂L/∂W 8.2 against 25.8 µs for 8 columns, 2.8 against 24 µs for 2; ∂L/∂x 5.6
            // against 27.4 µs for 2). A wide layer's Wᵀ would cost more to write out than the
            // packing it saves (measured in a run: its source W is no longer in cache).
            let narrow = fan_out < fan_in;
            let (x, d) = (View::row_major(&input, m, fan_in), View::row_major(&delta, m, fan_out));
            // ∂L/∂W = xᵀ·δ, or (δᵀ·x)ᵀ.
            let weight = if narrow {
                transpose(&matmul(d.transposed(), x), fan_out, fan_in)
            } else {
                matmul(x.transposed(), d)
            };
            // ∂L/∂x = δ·Wᵀ, through the ReLU that made x (zero where x = 0).
            let mut d_input = if narrow {
                matmul(
                    d,
                    View::row_major(&transpose(layer.weight, fan_in, fan_out), fan_out, fan_in),
                )
            } else {
                matmul(d, View::row_major(layer.weight, fan_in, fan_out).transposed())
            };
            for (d, &x) in d_input.iter_mut().zip(input.iter()) {
                *d = if x > 0.0 { *d } else { 0.0 };
            }
            delta = d_input;
            weight
        };
        grads.push(LayerGrad { weight, bias });
    }
    grads.reverse();
    grads
}

/// The layers over the host memory of `params` (weight, bias, weight, bias, ...).
fn layers<'a>(params: &'a [Cow<'a, [f32]>], shapes: &[[usize; 2]]) -> Vec<Layer<'a>> {
    params
        .chunks_exact(2)
        .zip(shapes)
        .map(|(p, &[fan_in, fan_out])| Layer {
            weight: &p[0],
            bias: &p[1],
            fan_in,
            fan_out,
        })
        .collect()
}

/// Each weight's `[fan_in, fan_out]`.
fn shapes<B: HostBackend>(params: &[FloatTensor<B>]) -> Vec<[usize; 2]> {
    params.chunks_exact(2).map(|p| B::dims2(&p[0])).collect()
}

/// The network's outputs on `rows` and every layer's activations.
pub(super) fn forward_host<B: HostBackend>(params: &[FloatTensor<B>], rows: &OneHotRows) -> Activations {
    let shapes = shapes::<B>(params);
    let host: Vec<Cow<[f32]>> = params.iter().map(B::host).collect();
    forward(&layers(&host, &shapes), rows)
}

/// What the backward pass needs of a forward pass: the parameters it ran with (shared, not
/// copied), the input rows and the hidden activations.
#[derive(Clone, Debug)]
pub(super) struct Tape<B: HostBackend> {
    pub params: Vec<FloatTensor<B>>,
    pub rows: Arc<OneHotRows>,
    pub hidden: Arc<Vec<Vec<f32>>>,
}

/// The op's backward: the written-out MLP backward from the outputs' gradient, registered
/// on each weight and bias that requires one.
#[derive(Debug)]
pub(super) struct MlpBackward;

impl<B: HostBackend, const N: usize> Backward<B, N> for MlpBackward {
    type State = Tape<B>;

    fn backward(self, ops: Ops<Self::State, N>, grads: &mut Gradients, _: &mut Checkpointer) {
        let d_output = grads.consume::<B>(&ops.node);
        let tape = ops.state;
        let shapes = shapes::<B>(&tape.params);
        let host: Vec<Cow<[f32]>> = tape.params.iter().map(B::host).collect();
        let layer_grads = backward(&layers(&host, &shapes), &tape.rows, &tape.hidden, &B::host(&d_output));
        let device = B::host_device(&d_output);
        let parents = ops.parents.chunks_exact(2);
        for ((parents, g), [fan_in, fan_out]) in parents.zip(layer_grads).zip(shapes) {
            if let Some(node) = &parents[0] {
                grads.register::<B>(node.id, B::from_host(g.weight, &[fan_in, fan_out], &device));
            }
            if let Some(node) = &parents[1] {
                grads.register::<B>(node.id, B::from_host(g.bias, &[fan_out], &device));
            }
        }
    }
}
