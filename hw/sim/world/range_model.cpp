// SPDX-License-Identifier: BSD-3-Clause
//
// The measurement-level range model's fitted table. Regenerate with
//   build/bin/lodestone-world fit-range --seed 1
// (radio-level runs of the firmware on simulated DW1000s at known distances and obstruction
// losses; see README.md) and paste its output here; test/sim/world_fidelity checks that both
// fidelities' range-error distributions agree.
#include "phone.hpp"

namespace lodestone::world
{

RangeModel RangeModel::fitted()
{
	RangeModel m;
	m.loss0_db = 40;
	m.step_db = 5;
	m.offset_m = {-0.0065, -0.0065, -0.0018, -0.0010, -0.0030, 0.0011,  -0.0019,
		      -0.0005, -0.0005, -0.0005, -0.0005, -0.0005, -0.0005, -0.0005};
	m.std_m = {0.0485, 0.0485, 0.0503, 0.0506, 0.0500, 0.0487, 0.0491,
		   0.0484, 0.0484, 0.0484, 0.0484, 0.0484, 0.0484, 0.0484};
	m.nlos_shape = 0.695;
	m.l50_db = 81.5;
	m.width_db = 0.8;
	m.fp_gap_nlos_db = 6.01;
	m.fp_gap_noise_db = 0.70;
	return m;
}

} // namespace lodestone::world
