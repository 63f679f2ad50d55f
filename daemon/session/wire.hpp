// SPDX-License-Identifier: BSD-3-Clause
//
// Conversions between the wire messages (proto/lodestone.proto, nanopb structs) and the
// estimator's inputs and outputs. One place, used by the daemon, the phone simulator and
// `lodestone replay --wire`, so every path quantizes exactly alike:
//   times      µs (uint64) <-> seconds (double): t = us / 1e6, us = round(t · 1e6)
//   positions  float [m], quaternions float, field float [µT], θ and σ float
//   ranges     sint32 [mm] <-> double [m]: m = mm / 1000, mm = round(m · 1000), clamped
//   NLOS hint  float, negative = unknown (also when RangeQuality is absent)
// The divisions are correctly rounded, so a time or range printed with at most 6 (3) decimals
// reads back as the same double the text gave.
#pragma once

#include <cstddef>
#include <cstdint>

#include "core/estimator.hpp"
#include "ls_msg.h"

namespace lodestone::session
{

/// Seconds of a µs timestamp.
double us_to_s(std::uint64_t us) noexcept;
/// µs of a time in seconds, rounded; negative or non-finite times give 0.
std::uint64_t s_to_us(double s) noexcept;

VioInput vio_from_msg(const lodestone_v1_VioPose &m) noexcept;
MagInput mag_from_msg(const lodestone_v1_MagSample &m) noexcept;
/// @p t_s is the range's time on the phone's clock (see ClockAlign); RangeReport carries the
/// tag's clock.
RangeInput range_from_msg(const lodestone_v1_RangeReport &m, double t_s) noexcept;

void vio_to_msg(const VioInput &v, lodestone_v1_VioPose &m) noexcept;
void mag_to_msg(const MagInput &v, lodestone_v1_MagSample &m) noexcept;
/// @p tag_time_us the tag's clock for the exchange.
void range_to_msg(const RangeInput &r, std::uint64_t tag_time_us, std::uint32_t tag_id,
		  lodestone_v1_RangeReport &m) noexcept;

/// PoseEstimate of an estimator output (device_id and input_seq are left to the caller).
void pose_to_msg(const PoseOutput &p, lodestone_v1_PoseEstimate &m) noexcept;
/// The estimator output a received PoseEstimate stands for (float precision).
PoseOutput pose_from_msg(const lodestone_v1_PoseEstimate &m) noexcept;

/// Copy a string into a nanopb char array, truncating. Always terminated.
void copy_str(char *dst, std::size_t cap, const char *src) noexcept;

} // namespace lodestone::session
