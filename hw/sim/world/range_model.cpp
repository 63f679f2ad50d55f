// SPDX-License-Identifier: BSD-3-Clause
//
// The measurement-level range model's fitted table. Regenerate with
//   build/bin/lodestone-world fit-range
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
	m.offset_m = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0};
	m.std_m = {0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05,
		   0.05};
	m.nlos_shape = 0.7;
	m.l50_db = 83;
	m.width_db = 1.5;
	return m;
}

} // namespace lodestone::world
