/*
 * sim.h — pitmill-sim, a GRBL 1.1 controller in a process.
 *
 * The simulator is split the way GRBL itself is:
 *   settings.c  $$ settings and coordinate data, kept in a state file (EEPROM)
 *   gcode.c     the G-code parser: one line -> modal state and motion targets
 *   planner.c   the 15-block planner and the motion it executes in time
 *   protocol.c  the serial side: RX buffer, real-time bytes, '$' commands,
 *               status reports, alarms and resets
 *   main.c      the pseudo-terminal, the clock, fault injection, logs
 * Each file's header says what it models and what it leaves out.
 *
 * Everything here runs in one thread against one `sim_t`. Time is simulated
 * seconds (`time`), which main.c advances at --speed times the real clock.
 */
#ifndef PITMILL_DRIVERS_SIM_SIM_H
#define PITMILL_DRIVERS_SIM_SIM_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#define SIM_RX_SIZE 128          /* GRBL 1.1 on an ATmega328p */
#define SIM_PLANNER_BLOCKS 15    /* BLOCK_BUFFER_SIZE 16, one slot always free */
#define SIM_LINE_MAX 80          /* LINE_BUFFER_SIZE: 79 characters and the NUL */
#define SIM_SETTINGS 133         /* $0 .. $132 */
#define SIM_VERSION "1.1h"
#define SIM_BANNER "Grbl " SIM_VERSION " ['$' for help]"

typedef enum sim_state {
	SIM_IDLE,
	SIM_RUN,
	SIM_HOLD,                /* Hold:1 while decelerating, Hold:0 once stopped */
	SIM_ALARM,
	SIM_HOME,
	SIM_CHECK,
	SIM_JOG,                 /* executing $J= moves */
} sim_state_t;

typedef struct sim_block {
	double start[3], target[3], unit[3];  /* machine coordinates, mm */
	double length;           /* mm */
	double nominal;          /* mm/s: feed or rapid, within every axis' max rate */
	double accel;            /* mm/s^2: within every axis' acceleration */
	double max_entry;        /* mm/s: junction limit with the block before */
	double entry;            /* mm/s: planned entry speed */
} sim_block_t;

typedef struct sim_gc {
	int motion;              /* 0, 1 or -1 (G80) */
	bool incremental;
	double unit;             /* mm per program unit */
	double feed;             /* mm/min, 0 = undefined */
	double spindle;          /* S, rpm */
	int spindle_dir;         /* 0 M5, 3 M3, 4 M4 */
	int coolant;             /* 0 M9, 7, 8 */
	int coord;               /* 0..5 = G54..G59 */
	int plane;               /* 17, 18, 19 */
	int tool;
	double pos[3];           /* machine coordinates of the last target */
} sim_gc_t;

typedef struct sim {
	/* settings.c: GRBL's EEPROM */
	double setting[SIM_SETTINGS];
	double coord[6][3], g28[3], g30[3];
	const char *state_path;

	/* gcode.c */
	sim_gc_t gc;
	double g92[3];

	/* planner.c */
	sim_block_t block[SIM_PLANNER_BLOCKS];
	int head, count;
	double plan_pos[3];      /* machine position at the end of the last block */
	double prev_unit[3], prev_nominal;
	double mpos[3];          /* where the tool is */
	double speed;            /* mm/s along the current block */
	double s;                /* mm travelled into the current block */
	double time;             /* simulated seconds */
	double dwell_until;      /* G4 in progress while time < dwell_until */
	double home_until;       /* $H in progress while state == SIM_HOME */

	/* protocol.c */
	sim_state_t state;
	bool hold;               /* feed hold requested */
	bool check_mode;
	bool critical;           /* a limit alarm: only a reset is accepted */
	int alarm;
	char rx[SIM_RX_SIZE];
	size_t rx_len;
	char line[256];          /* the line being received */
	size_t line_len;
	bool line_pending;       /* `line` is complete but waits for planner room */
	bool answer_after_dwell; /* a G4's `ok` is due when the dwell ends */
	bool answer_after_home;
	bool answer_after_probe; /* a G38.2's `ok` is due when the probe has stopped */
	bool jog_cancel;         /* 0x85: decelerating, then the jog blocks are flushed */
	bool spindle_stop_ovr;   /* 0x9E in Hold: the spindle stands until the cycle resumes */

	/* the probe input: a touch plate whose top is at machine Z probe_z */
	double probe_z;          /* NAN: no plate, a probe never touches */
	bool probing;            /* a G38.2 move is under way */
	bool probe_touched;      /* the input tripped: decelerating to a stop */
	double probe_pos[3];     /* machine position where it tripped */
	bool probe_ok;           /* the last probe touched */
	double last_wco[3];
	unsigned reports;
	char *out;
	size_t out_len, out_cap;

	/* counters */
	uint64_t overflow_bytes, gcode_lines, oks, errors, alarms, pits, resets;
	uint64_t boots;          /* power-ons, and resets on opening the port (--reset-on-open) */
	uint64_t eeprom_writes_with_input;  /* EEPROM written while more input waited */
	double starved;          /* simulated seconds the planner sat empty between blocks */
	double empty_since;      /* < 0: not counting */

	/* pit log */
	FILE *pit_log;
	bool plunging;
	double bottom[3], bottom_time;  /* work coordinates of the deepest point so far */
	double last_wz;

	/* fault injection (main.c sets, protocol.c acts) */
	uint64_t alarm_at, garble_every;
	uint64_t reset_at;       /* at this G-code line the board resets, as a 0x18 from elsewhere would */
	bool stall_due;          /* the stall-at line was reached: main.c freezes */
	uint64_t stall_at;
	uint64_t drop_after;
	bool drop_due;
	uint64_t unplug_at;      /* at this G-code line the cable is pulled (main.c), once */
	bool unplug_due;
} sim_t;

/* settings.c */
void sim_settings_defaults(sim_t *sim);
int sim_settings_load(sim_t *sim, const char *path, char *err, size_t errsz);
int sim_settings_save(const sim_t *sim);
/* $x=v: 0 or a GRBL error code. */
int sim_setting_set(sim_t *sim, int id, double value);
bool sim_setting_exists(int id);
void sim_report_settings(sim_t *sim);
void sim_report_offsets(sim_t *sim);

/* gcode.c: 0 ok, a GRBL error code, or SIM_BLOCKED (retry when the planner has room) */
#define SIM_BLOCKED 1000
#define SIM_DEFERRED 1001        /* accepted; the answer comes when it has finished (G4, $H) */
#define SIM_NO_ANSWER 1002       /* an alarm took over: the line is never answered */
int sim_gcode_execute(sim_t *sim, const char *compact_line);
/* The line after "$J=": 0, a GRBL error code, or SIM_BLOCKED. */
int sim_jog_execute(sim_t *sim, const char *compact_line);
void sim_gcode_reset(sim_t *sim);
/* Work coordinate offset: the active G54..G59 plus G92. */
void sim_wco(const sim_t *sim, double wco[3]);

/* planner.c */
bool sim_planner_full(const sim_t *sim);
bool sim_planner_empty(const sim_t *sim);
/* Queues a straight move to `target` (machine mm); feed in mm/min, or rapid. */
void sim_plan_line(sim_t *sim, const double target[3], double feed, bool rapid);
void sim_planner_flush(sim_t *sim);
/* Runs motion for `dt` simulated seconds (calls sim_process_input as blocks free up). */
void sim_advance(sim_t *sim, double dt);
/* Soft limits ($20): true if `target` is outside [-$13x, 0]. */
bool sim_outside_travel(const sim_t *sim, const double target[3]);

/* protocol.c */
void sim_power_on(sim_t *sim);
void sim_receive(sim_t *sim, const unsigned char *buf, size_t n);
void sim_process_input(sim_t *sim);
void sim_reset(sim_t *sim);
void sim_raise_alarm(sim_t *sim, int code, bool critical);
void sim_printf(sim_t *sim, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
void sim_answer(sim_t *sim, int status);
void sim_report_status(sim_t *sim);
/* The probe stopped (touched) or ran out of travel: [PRB:], ALARM:5, `ok`. */
void sim_probe_finished(sim_t *sim);

#endif
