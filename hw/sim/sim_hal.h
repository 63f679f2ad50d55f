/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file sim_hal.h
 * @brief The DW1000 HAL backed by the register-level model, with a model of the host.
 *
 * struct sim_host stands for one Raspberry Pi: its firmware runs in short service calls
 * started by the scheduler (on an IRQ edge, after the host's interrupt latency, or at the
 * timeout the firmware asked for). Inside a call, host time advances by what the host really
 * spends: each SPI transaction costs a fixed ioctl overhead plus its bits at the SPI clock,
 * reading the clock costs a little, and a sleep (irq_wait with the line low) costs its
 * timeout. The chip sees every access at that host time. When the call returns, the host is
 * busy until the time it reached; the next wake cannot be earlier.
 *
 * Fault injection (SQLite test_vfs style): transfers number fail_from .. fail_from +
 * fail_count - 1 (counting from 1) return -EIO without reaching the chip.
 */
#ifndef SIM_HAL_H
#define SIM_HAL_H

#include <stdbool.h>
#include <stdint.h>

#include "dw1000.h"
#include "dw1000_model.h"
#include "sim_sched.h"

#ifdef __cplusplus
extern "C" {
#endif

struct sim_host_params {
	double spi_overhead_us; /**< per transaction (spidev ioctl on a Pi Zero) */
	double irq_latency_us;  /**< GPIO edge to the event loop running */
	double irq_jitter_us;   /**< uniform extra latency */
	double time_call_us;    /**< one clock read */
};

struct sim_host {
	struct dw1000_model *chip;
	struct sim_sched *sched;
	struct sim_host_params p;
	struct sim_rng rng;
	int64_t t_ps;          /**< host time inside a service call */
	int64_t busy_until_ps; /**< end of the last service call */
	uint64_t spi_calls;
	uint64_t fail_from; /**< first failing transfer (1-based), 0 = none */
	uint64_t fail_count;
	uint64_t spi_failures;
	/* waking the firmware */
	void (*wake)(void *obj, int64_t t_ps);
	void *wake_obj;
	int64_t wake_at_ps; /**< pending wake, INT64_MAX = none */
	uint64_t wake_gen;
};

void sim_host_params_default(struct sim_host_params *p);

/** @brief Bind a host to its chip; the chip's IRQ line then wakes @p wake. */
void sim_host_init(struct sim_host *h, struct dw1000_model *chip, struct sim_sched *sched,
		   const struct sim_host_params *p, uint64_t seed,
		   void (*wake)(void *obj, int64_t t_ps), void *wake_obj);

/** @brief Ask for a wake at @p t_ps (never before the host is free; keeps the earliest). */
void sim_host_wake_at(struct sim_host *h, int64_t t_ps);

/** @brief Begin a service call at the scheduler's current time. */
void sim_host_begin(struct sim_host *h, int64_t t_ps);
/** @brief End it: the host is busy until its current time. */
void sim_host_end(struct sim_host *h);

/** The HAL operations; ctx is a struct sim_host. */
extern const struct dw1000_hal_ops sim_hal_ops;

#ifdef __cplusplus
}
#endif
#endif /* SIM_HAL_H */
