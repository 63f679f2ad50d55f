// SPDX-License-Identifier: BSD-3-Clause
#include "core/fixed.hpp"

namespace lodestone::fx
{
namespace
{

// Phi(x) = (1 + erf(x / sqrt 2)) / 2 by the Maclaurin series of erf; |x| <= 3.6 here, where
// 90 terms are accurate to ~1e-15 in double.
constexpr double normal_cdf(double x)
{
	const double z = x * 0.707106781186547524400844362104849039;
	double term = z, sum = z;
	for (int n = 1; n < 90; n++) {
		term *= -z * z / n;
		sum += term / (2 * n + 1);
	}
	return 0.5 + sum * 0.564189583547756286948079451560772586; // 1/sqrt(pi)
}

constexpr double normal_pdf(double x)
{
	return 0.398942280401432677939946059934381868 * det::exp(-0.5 * x * x);
}

constexpr Tables build()
{
	Tables t{};
	for (std::size_t i = 0; i < t.sin.size(); i++) {
		double s = 0, c = 0;
		det::sincos(2 * det::kPi * static_cast<double>(i) /
				    static_cast<double>(t.sin.size()),
			    s, c);
		t.sin[i] = static_cast<std::int16_t>(round_to_i64(s * kTrigOne));
	}
	// Quantiles of N(0, 1) at the cell centres (i + 0.5) / n, by Newton's method from the
	// previous quantile (they increase monotonically, so a few steps suffice).
	double x = -3.49;
	const double n = static_cast<double>(t.gauss.size());
	for (std::size_t i = 0; i < t.gauss.size(); i++) {
		const double p = (static_cast<double>(i) + 0.5) / n;
		for (int it = 0; it < 20; it++) {
			const double step = (normal_cdf(x) - p) / normal_pdf(x);
			x -= step;
			if (step < 1e-12 && step > -1e-12) {
				break;
			}
		}
		t.gauss[i] = static_cast<std::int16_t>(round_to_i64(x * kGaussOne));
	}
	return t;
}

} // namespace

constinit const Tables kTables = build();

bam16 atan2_bam(double y, double x)
{
	return to_bam(det::atan2(y, x));
}

} // namespace lodestone::fx
