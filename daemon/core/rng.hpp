// SPDX-License-Identifier: BSD-3-Clause
//
// The filter's random numbers: xoshiro128+ (Blackman & Vigna, "Scrambled linear pseudorandom
// number generators", 2018) — 32-bit operations only, so it is as fast on the ARM1176 as on
// x86, and exactly reproducible everywhere for a seed. Seeded through SplitMix64. Gaussian
// draws come from the quantile table in fixed.hpp, so the fixed-point filter and its double
// reference consume the same stream and see the same noise values.
#pragma once

#include <cstdint>

#include "core/fixed.hpp"

namespace lodestone
{

class Rng
{
      public:
	explicit Rng(std::uint64_t seed) noexcept
	{
		for (auto &w : s_) {
			seed += 0x9E3779B97F4A7C15ull; // SplitMix64
			std::uint64_t z = seed;
			z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
			z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
			w = static_cast<std::uint32_t>((z ^ (z >> 31)) >> 16);
		}
		if ((s_[0] | s_[1] | s_[2] | s_[3]) == 0) {
			s_[0] = 1;
		}
	}

	/// xoshiro128+ output: the sum scrambler is weak only in the lowest bits, and every use
	/// here takes the top 24 (two 12-bit table indices) or converts to a double.
	std::uint32_t next() noexcept
	{
		const std::uint32_t result = s_[0] + s_[3];
		const std::uint32_t t = s_[1] << 9;
		s_[2] ^= s_[0];
		s_[3] ^= s_[1];
		s_[1] ^= s_[2];
		s_[0] ^= s_[3];
		s_[2] ^= t;
		s_[3] = rotl(s_[3], 11);
		return result;
	}

	/// Uniform in [0, 1) with 32 bits (for the double paths: init, resampling offsets).
	double uniform() noexcept
	{
		return static_cast<double>(next()) * (1.0 / 4294967296.0);
	}

	/// N(0, 1) in Q4.12 from the top 12 bits of @p r.
	static std::int32_t gauss_q12(std::uint32_t r) noexcept
	{
		return fx::tables().gauss[r >> (32 - fx::kGaussBits)];
	}

	/// N(0, 1) as a double, same table.
	double gauss() noexcept
	{
		return static_cast<double>(gauss_q12(next())) / fx::kGaussOne;
	}

      private:
	static std::uint32_t rotl(std::uint32_t x, int k) noexcept
	{
		return (x << k) | (x >> (32 - k));
	}

	std::uint32_t s_[4];
};

} // namespace lodestone
