//! OpenSim's `SimmSpline`: the Forsythe–Malcolm–Moler cubic spline (end conditions from cubics
//! through the four end points), linear extrapolation with the end slopes outside the knots.

/// A cubic spline `y(x)` with its derivative.
#[derive(Debug, Clone)]
pub struct SimmSpline {
    x: Vec<f64>,
    y: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    d: Vec<f64>,
}

impl SimmSpline {
    /// Fit through the knots (`x` strictly increasing, at least 2 knots).
    pub fn new(x: &[f64], y: &[f64]) -> Self {
        let n = x.len();
        assert!(n >= 2 && y.len() == n, "spline needs >= 2 matching knots");
        let (mut b, mut c, mut d) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        if n < 3 {
            b[0] = (y[1] - y[0]) / (x[1] - x[0]);
            b[1] = b[0];
            return Self {
                x: x.to_vec(),
                y: y.to_vec(),
                b,
                c,
                d,
            };
        }
        let nm1 = n - 1;
        d[0] = x[1] - x[0];
        c[1] = (y[1] - y[0]) / d[0];
        for i in 1..nm1 {
            d[i] = x[i + 1] - x[i];
            b[i] = 2.0 * (d[i - 1] + d[i]);
            c[i + 1] = (y[i + 1] - y[i]) / d[i];
            c[i] = c[i + 1] - c[i];
        }
        b[0] = -d[0];
        b[nm1] = -d[n - 2];
        c[0] = 0.0;
        c[nm1] = 0.0;
        if n > 3 {
            c[0] = c[2] / (x[3] - x[1]) - c[1] / (x[2] - x[0]);
            c[nm1] = c[n - 2] / (x[nm1] - x[n - 3]) - c[n - 3] / (x[n - 2] - x[n - 4]);
            c[0] = c[0] * d[0] * d[0] / (x[3] - x[0]);
            c[nm1] = -c[nm1] * d[n - 2] * d[n - 2] / (x[nm1] - x[n - 4]);
        }
        for i in 1..n {
            let t = d[i - 1] / b[i - 1];
            b[i] -= t * d[i - 1];
            c[i] -= t * c[i - 1];
        }
        c[nm1] /= b[nm1];
        for i in (0..nm1).rev() {
            c[i] = (c[i] - d[i] * c[i + 1]) / b[i];
        }
        b[nm1] = (y[nm1] - y[n - 2]) / d[n - 2] + d[n - 2] * (c[n - 2] + 2.0 * c[nm1]);
        for i in 0..nm1 {
            b[i] = (y[i + 1] - y[i]) / d[i] - d[i] * (c[i + 1] + 2.0 * c[i]);
            d[i] = (c[i + 1] - c[i]) / d[i];
            c[i] *= 3.0;
        }
        c[nm1] *= 3.0;
        d[nm1] = d[n - 2];
        Self {
            x: x.to_vec(),
            y: y.to_vec(),
            b,
            c,
            d,
        }
    }

    /// Value and first derivative at `t`.
    pub fn eval(&self, t: f64) -> (f64, f64) {
        let n = self.x.len();
        if t <= self.x[0] {
            return (self.y[0] + (t - self.x[0]) * self.b[0], self.b[0]);
        }
        if t >= self.x[n - 1] {
            return (self.y[n - 1] + (t - self.x[n - 1]) * self.b[n - 1], self.b[n - 1]);
        }
        // Few knots: a linear scan beats a binary search here.
        let mut i = 0;
        while i + 2 < n && t >= self.x[i + 1] {
            i += 1;
        }
        let dx = t - self.x[i];
        let v = self.y[i] + dx * (self.b[i] + dx * (self.c[i] + dx * self.d[i]));
        let dv = self.b[i] + dx * (2.0 * self.c[i] + 3.0 * dx * self.d[i]);
        (v, dv)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn interpolates_knots_and_cubics_exactly() {
        let x = [0.0, 0.5, 1.2, 2.0, 3.1];
        let y: Vec<f64> = x.iter().map(|t| 1.0 - 2.0 * t + 0.5 * t * t - 0.25 * t * t * t).collect();
        let s = SimmSpline::new(&x, &y);
        for (t, v) in x.iter().zip(&y) {
            assert!((s.eval(*t).0 - v).abs() < 1e-12);
        }
        // FMM end conditions reproduce a cubic exactly, derivative included.
        let (v, dv) = s.eval(1.7);
        assert!((v - (1.0 - 3.4 + 0.5 * 2.89 - 0.25 * 4.913)).abs() < 1e-9);
        assert!((dv - (-2.0 + 1.7 - 0.75 * 2.89)).abs() < 1e-9);
    }
}
