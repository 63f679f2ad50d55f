/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file twr_time.h
 * @brief DW1000 timestamp arithmetic: the one place 40-bit wraparound is handled.
 *
 * A DW1000 timestamp counts ticks of 1 / (128 * 499.2 MHz) ~= 15.65 ps in a 40-bit counter that
 * wraps every 2^40 ticks ~= 17.21 s (User Manual §3.2, §4.1.6). Every subtraction or addition of
 * timestamps anywhere in the firmware goes through twr_ts_diff() / twr_ts_add(), so a wrap in
 * the middle of an exchange costs nothing. Delayed transmission ignores the low 9 bits of
 * DX_TIME (User Manual §3.3: the transmitter runs on the 125 MHz clock, 512 ticks ~= 8 ns), so
 * the time a frame really leaves is twr_ts_tx_time().
 *
 * Pure functions; no state.
 */
#ifndef TWR_TIME_H
#define TWR_TIME_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define TWR_TS_BITS       40
#define TWR_TS_MASK       ((UINT64_C(1) << TWR_TS_BITS) - 1)
/** DX_TIME bits the chip honours (low 9 bits are ignored). */
#define TWR_TS_DX_MASK    (TWR_TS_MASK & ~UINT64_C(0x1FF))
/** Ticks per second: 128 * 499.2 MHz. */
#define TWR_TICKS_PER_S   INT64_C(63897600000)
/** Speed of radio waves in air (c / 1.000293) [m/s]; the same constant the simulator uses. */
#define TWR_C_AIR_M_PER_S (299792458.0 / 1.000293)
/** One tick of time of flight in metres (~4.690 mm). */
#define TWR_TICK_M        (TWR_C_AIR_M_PER_S / 63897600000.0)

/** @brief (@p ts + @p delta_ticks) modulo 2^40. */
uint64_t twr_ts_add(uint64_t ts, int64_t delta_ticks);

/**
 * @brief Signed difference @p later - @p earlier of two 40-bit timestamps, in
 *        (-2^39, 2^39] ticks: correct across one wrap as long as the true interval is shorter
 *        than half the counter period (~8.6 s).
 */
int64_t twr_ts_diff(uint64_t later, uint64_t earlier);

/** @brief The time the chip actually uses for DX_TIME @p dx: low 9 bits cleared. */
uint64_t twr_ts_dx(uint64_t dx);

/**
 * @brief TX timestamp the chip reports for a delayed transmission at @p dx:
 *        (dx with the low 9 bits cleared) + TX antenna delay, modulo 2^40.
 */
uint64_t twr_ts_tx_time(uint64_t dx, uint16_t tx_antenna_delay_ticks);

/** @brief Microseconds to ticks (exact: 63897.6 ticks per us, rounded down). */
int64_t twr_us_to_ticks(int64_t us);

/** @brief Ticks to microseconds (rounded toward zero). */
int64_t twr_ticks_to_us(int64_t ticks);

/** The six timestamps of one asymmetric double-sided exchange, each in its device's clock. */
struct twr_timestamps {
	uint64_t poll_tx;  /**< tag clock */
	uint64_t resp_rx;  /**< tag clock */
	uint64_t final_tx; /**< tag clock */
	uint64_t poll_rx;  /**< beacon clock */
	uint64_t resp_tx;  /**< beacon clock */
	uint64_t final_rx; /**< beacon clock */
};

/** Longest interval the formula accepts [ticks] (2^31 ticks ~= 33.6 ms): keeps products < 2^62. */
#define TWR_MAX_INTERVAL_TICKS (INT64_C(1) << 31)

/**
 * @brief Time of flight by asymmetric double-sided TWR:
 *        ToF = (Ra * Rb - Da * Db) / (Ra + Rb + Da + Db)
 *        with Ra = resp_rx - poll_tx, Da = final_tx - resp_rx (tag clock) and
 *        Rb = final_rx - resp_tx, Db = resp_tx - poll_rx (beacon clock). The clock offset
 *        cancels to first order whatever the reply times (Decawave APS013, double-sided
 *        two-way ranging; Neirynck et al. 2016). Products are exact in 64-bit integers;
 *        only the final division is floating point.
 * @param[out] tof_ticks time of flight [ticks] (may be slightly negative at ~0 m with noise)
 * @retval 0 success
 * @retval -ERANGE an interval is not in (0, TWR_MAX_INTERVAL_TICKS)
 */
__attribute__((warn_unused_result)) int twr_ds_tof(const struct twr_timestamps *ts,
						   double *tof_ticks);

/**
 * @brief Single-sided time of flight from the same exchange, (Ra - Db) / 2, with no clock
 *        correction: what DS-TWR removes (error ~ Db * clock offset / 2).
 * @retval 0 success
 * @retval -ERANGE as twr_ds_tof()
 */
__attribute__((warn_unused_result)) int twr_ss_tof(const struct twr_timestamps *ts,
						   double *tof_ticks);

#ifdef __cplusplus
}
#endif
#endif /* TWR_TIME_H */
