/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file app_main.h
 * @brief The event loop shared by lodestone-beacon and lodestone-tag.
 */
#ifndef APP_MAIN_H
#define APP_MAIN_H

#include "config.h"

/** @brief Run the program for @p role; returns the process exit status (0, 1 or 2). */
int app_main(enum node_role role, int argc, char **argv);

#endif /* APP_MAIN_H */
