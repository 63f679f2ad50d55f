/* SPDX-License-Identifier: BSD-3-Clause */
#include <errno.h>

#include "twr_time.h"

uint64_t twr_ts_add(uint64_t ts, int64_t delta_ticks)
{
	/* Two's complement addition modulo 2^64, then modulo 2^40: exact for any sign. */
	return (ts + (uint64_t)delta_ticks) & TWR_TS_MASK;
}

int64_t twr_ts_diff(uint64_t later, uint64_t earlier)
{
	uint64_t d = (later - earlier) & TWR_TS_MASK;

	/* Sign-extend bit 39; exactly half a period counts as positive. */
	if (d > (UINT64_C(1) << (TWR_TS_BITS - 1))) {
		return (int64_t)d - (INT64_C(1) << TWR_TS_BITS);
	}
	return (int64_t)d;
}

uint64_t twr_ts_dx(uint64_t dx)
{
	return dx & TWR_TS_DX_MASK;
}

uint64_t twr_ts_tx_time(uint64_t dx, uint16_t tx_antenna_delay_ticks)
{
	return twr_ts_add(twr_ts_dx(dx), (int64_t)tx_antenna_delay_ticks);
}

int64_t twr_us_to_ticks(int64_t us)
{
	return us * 638976 / 10;
}

int64_t twr_ticks_to_us(int64_t ticks)
{
	return ticks * 10 / 638976;
}

struct intervals {
	int64_t ra, rb, da, db;
};

static int intervals_of(const struct twr_timestamps *ts, struct intervals *iv)
{
	iv->ra = twr_ts_diff(ts->resp_rx, ts->poll_tx);
	iv->da = twr_ts_diff(ts->final_tx, ts->resp_rx);
	iv->rb = twr_ts_diff(ts->final_rx, ts->resp_tx);
	iv->db = twr_ts_diff(ts->resp_tx, ts->poll_rx);
	const int64_t v[4] = {iv->ra, iv->da, iv->rb, iv->db};

	for (int i = 0; i < 4; i++) {
		if (v[i] <= 0 || v[i] >= TWR_MAX_INTERVAL_TICKS) {
			return -ERANGE;
		}
	}
	return 0;
}

int twr_ds_tof(const struct twr_timestamps *ts, double *tof_ticks)
{
	struct intervals iv;
	int ret = intervals_of(ts, &iv);

	if (ret != 0) {
		return ret;
	}
	/* Each product < 2^62, so the difference is exact in int64. */
	const int64_t num = iv.ra * iv.rb - iv.da * iv.db;
	const int64_t den = iv.ra + iv.rb + iv.da + iv.db;

	*tof_ticks = (double)num / (double)den;
	return 0;
}

int twr_ss_tof(const struct twr_timestamps *ts, double *tof_ticks)
{
	struct intervals iv;
	int ret = intervals_of(ts, &iv);

	if (ret != 0) {
		return ret;
	}
	*tof_ticks = (double)(iv.ra - iv.db) / 2.0;
	return 0;
}
