//! Colour difference as a person sees it: linear sRGB to CIELAB (D65) and the CIEDE2000
//! difference ΔE₀₀ between two CIELAB colours (CIE 142-2001, in the form of Sharma, Wu and
//! Dalal 2005, whose test pairs the unit tests check). A ΔE₀₀ of 1 is about the smallest
//! difference a viewer notices side by side.

/// A colour in CIELAB: lightness L* (0–100) and the opponent axes a*, b*.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lab {
    /// Lightness L*, 0 (black) to 100 (white).
    pub l: f64,
    /// Green (negative) to red (positive), a*.
    pub a: f64,
    /// Blue (negative) to yellow (positive), b*.
    pub b: f64,
}

/// CIELAB of a linear sRGB colour (each channel 0–1), white at D65.
pub fn lab_from_linear_srgb(rgb: [f64; 3]) -> Lab {
    let [r, g, b] = rgb;
    // sRGB primaries to XYZ, each divided by the D65 white's X, Y, Z (0.95047, 1, 1.08883).
    let x = (0.412_456_4 * r + 0.357_576_1 * g + 0.180_437_5 * b) / 0.950_47;
    let y = 0.212_672_9 * r + 0.715_152_2 * g + 0.072_175_0 * b;
    let z = (0.019_333_9 * r + 0.119_192_0 * g + 0.950_304_1 * b) / 1.088_83;
    // The cube root, with its linear segment below (6/29)³ so that black is finite.
    let f = |t: f64| {
        const EPS: f64 = 216.0 / 24_389.0;
        if t > EPS { t.cbrt() } else { t * (841.0 / 108.0) + 4.0 / 29.0 }
    };
    let (fx, fy, fz) = (f(x), f(y), f(z));
    Lab { l: 116.0 * fy - 16.0, a: 500.0 * (fx - fy), b: 200.0 * (fy - fz) }
}

/// CIEDE2000 colour difference ΔE₀₀ between `p` and `q` (kL = kC = kH = 1). Symmetric.
pub fn delta_e_2000(p: Lab, q: Lab) -> f64 {
    let pow7 = |c: f64| c.powi(7);
    let twenty_five7 = pow7(25.0);
    let c_mean = (p.a.hypot(p.b) + q.a.hypot(q.b)) / 2.0;
    // a* stretched so that neutral colours' hues weigh less (the G factor).
    let g = 0.5 * (1.0 - (pow7(c_mean) / (pow7(c_mean) + twenty_five7)).sqrt());
    let (a1, a2) = ((1.0 + g) * p.a, (1.0 + g) * q.a);
    let (c1, c2) = (a1.hypot(p.b), a2.hypot(q.b));
    let hue = |b: f64, a: f64| if b == 0.0 && a == 0.0 { 0.0 } else { b.atan2(a).to_degrees().rem_euclid(360.0) };
    let (h1, h2) = (hue(p.b, a1), hue(q.b, a2));
    let chromatic = c1 * c2 != 0.0;
    let dh = if !chromatic {
        0.0
    } else if (h2 - h1).abs() <= 180.0 {
        h2 - h1
    } else if h2 - h1 > 180.0 {
        h2 - h1 - 360.0
    } else {
        h2 - h1 + 360.0
    };
    let dl = q.l - p.l;
    let dc = c2 - c1;
    let dh_big = 2.0 * (c1 * c2).sqrt() * (dh.to_radians() / 2.0).sin();
    let l_bar = (p.l + q.l) / 2.0;
    let c_bar = (c1 + c2) / 2.0;
    let h_bar = if !chromatic {
        h1 + h2
    } else if (h1 - h2).abs() <= 180.0 {
        (h1 + h2) / 2.0
    } else if h1 + h2 < 360.0 {
        (h1 + h2 + 360.0) / 2.0
    } else {
        (h1 + h2 - 360.0) / 2.0
    };
    let cos_deg = |d: f64| d.to_radians().cos();
    let t = 1.0 - 0.17 * cos_deg(h_bar - 30.0) + 0.24 * cos_deg(2.0 * h_bar) + 0.32 * cos_deg(3.0 * h_bar + 6.0) - 0.20 * cos_deg(4.0 * h_bar - 63.0);
    let d_theta = 30.0 * (-((h_bar - 275.0) / 25.0).powi(2)).exp();
    let r_c = 2.0 * (pow7(c_bar) / (pow7(c_bar) + twenty_five7)).sqrt();
    let s_l = 1.0 + 0.015 * (l_bar - 50.0).powi(2) / (20.0 + (l_bar - 50.0).powi(2)).sqrt();
    let s_c = 1.0 + 0.045 * c_bar;
    let s_h = 1.0 + 0.015 * c_bar * t;
    let r_t = -(2.0 * d_theta).to_radians().sin() * r_c;
    let (l, c, h) = (dl / s_l, dc / s_c, dh_big / s_h);
    (l * l + c * c + h * h + r_t * c * h).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lab(l: f64, a: f64, b: f64) -> Lab {
        Lab { l, a, b }
    }

    #[test]
    fn delta_e_2000_matches_sharmas_published_test_pairs() {
        // Pairs 1, 2, 7, 13–15 (the hue mean's branches about 0°/360°), 17–20, 25 and 34
        // (near black) of Sharma, Wu and Dalal's table, to its four decimals.
        let pairs = [
            (lab(50.0, 2.6772, -79.7751), lab(50.0, 0.0, -82.7485), 2.0425),
            (lab(50.0, 3.1571, -77.2803), lab(50.0, 0.0, -82.7485), 2.8615),
            (lab(50.0, 0.0, 0.0), lab(50.0, -1.0, 2.0), 2.3669),
            (lab(50.0, 2.49, -0.001), lab(50.0, -2.49, 0.0009), 7.1792),
            (lab(50.0, 2.49, -0.001), lab(50.0, -2.49, 0.0010), 7.1792),
            (lab(50.0, 2.49, -0.001), lab(50.0, -2.49, 0.0011), 7.2195),
            (lab(50.0, 2.5, 0.0), lab(73.0, 25.0, -18.0), 27.1492),
            (lab(50.0, 2.5, 0.0), lab(61.0, -5.0, 29.0), 22.8977),
            (lab(50.0, 2.5, 0.0), lab(56.0, -27.0, -3.0), 31.9030),
            (lab(50.0, 2.5, 0.0), lab(58.0, 24.0, 15.0), 19.4535),
            (lab(60.2574, -34.0099, 36.2677), lab(60.4626, -34.1751, 39.4387), 1.2644),
            (lab(2.0776, 0.0795, -1.1350), lab(0.9033, -0.0636, -0.5514), 0.9082),
        ];
        for (k, (p, q, expected)) in pairs.into_iter().enumerate() {
            let forth = delta_e_2000(p, q);
            let back = delta_e_2000(q, p);
            assert!((forth - expected).abs() < 5e-5, "pair {k}: {forth:.5}, expected {expected}");
            assert!((back - forth).abs() < 1e-9, "pair {k}: not symmetric ({forth} against {back})");
        }
    }

    #[test]
    fn lab_of_the_srgb_primaries_and_greys_has_its_known_values() {
        let close = |got: Lab, want: (f64, f64, f64), what: &str| {
            assert!((got.l - want.0).abs() < 0.01 && (got.a - want.1).abs() < 0.02 && (got.b - want.2).abs() < 0.02, "{what}: {got:?}, expected {want:?}");
        };
        close(lab_from_linear_srgb([1.0, 1.0, 1.0]), (100.0, 0.0, 0.0), "white");
        close(lab_from_linear_srgb([0.0, 0.0, 0.0]), (0.0, 0.0, 0.0), "black");
        // Mid grey: Y = 0.18 gives L* = 116·0.18^(1/3) − 16.
        close(lab_from_linear_srgb([0.18; 3]), (116.0 * 0.18f64.cbrt() - 16.0, 0.0, 0.0), "grey");
        close(lab_from_linear_srgb([1.0, 0.0, 0.0]), (53.24, 80.09, 67.20), "red");
        close(lab_from_linear_srgb([0.0, 1.0, 0.0]), (87.73, -86.18, 83.18), "green");
        close(lab_from_linear_srgb([0.0, 0.0, 1.0]), (32.30, 79.19, -107.86), "blue");
        // The decode the measures read pictures with (IEC 61966-2-1).
        let decode = |v: u8| f64::from(crate::lightfield::textures::srgb_to_linear(v));
        assert_eq!(decode(0), 0.0);
        assert_eq!(decode(255), 1.0);
        assert!((decode(188) - 0.5029).abs() < 1e-3);
    }
}
