/*
 * planner.c — pitmill-sim's motion: GRBL's 15-block planner and the moves it
 * executes in simulated time.
 *
 * Each block is one straight move. Its nominal speed is the programmed feed
 * (or the rapid rate) cut down so that no axis exceeds its own maximum rate:
 * along the unit vector u, axis i moves at v·|u_i|, so v ≤ $(110+i)/|u_i| for
 * every axis. Its acceleration is limited the same way: a ≤ $(120+i)/|u_i|.
 *
 * Between two blocks the speed may not jump. GRBL's junction deviation model
 * ($11 = δ) lets the tool pass a corner of angle θ at the speed whose
 * centripetal acceleration on a circle of deviation δ equals a:
 *     sin(θ/2) = sqrt((1 − cos θ)/2),  v_j² = a·δ·sin(θ/2) / (1 − sin(θ/2)),
 * with cos θ = −u_prev·u. A straight continuation has no limit, a reversal
 * stops. δ = 0 stops at every corner.
 *
 * The planned entry speeds come from GRBL's backward pass: the last block
 * must end at rest, so working backwards every block may enter no faster
 * than it can still brake from within its length: v_entry² ≤ v_exit² + 2aL.
 * The forward limit (a block cannot enter faster than the one before could
 * accelerate to) needs no pass here: the executor below never accelerates
 * faster than a, so it simply arrives slower when it must.
 *
 * Execution integrates the trapezoid in steps of 0.5 ms of simulated time:
 * accelerate at a up to the nominal speed, but never above the speed from
 * which the block's exit speed is still reachable, sqrt(v_exit² + 2a·rest).
 * A feed hold replaces the target by zero: the tool decelerates at the
 * current block's a, across block boundaries if needed (Hold:1), and stops
 * (Hold:0) at most v²/(2·a_min) further on, where a_min is the smallest
 * axis acceleration (no block's a is smaller).
 *
 * A jog cancel is such a hold, after which the jog blocks are flushed. A
 * probe (G38.2) trips where the tool reaches the touch plate's top; the
 * position of that step is the contact, and the move then decelerates to a
 * stop like a hold (GRBL's motion cancel), and the rest of it is flushed.
 *
 * Not modelled: step generation (AMASS, step timing), GRBL's minimum planner
 * speed, the spindle's own dynamics, overrides.
 */
#include "drivers/sim/sim.h"

#include "common/macro.h"

#include <math.h>
#include <string.h>

#define STEP_SECONDS 0.0005

static sim_block_t *nth_block(sim_t *sim, int k) { return &sim->block[(sim->head + k) % SIM_PLANNER_BLOCKS]; }

bool sim_planner_full(const sim_t *sim) { return sim->count >= SIM_PLANNER_BLOCKS; }
bool sim_planner_empty(const sim_t *sim) { return sim->count == 0; }

bool sim_outside_travel(const sim_t *sim, const double target[3])
{
	for (int i = 0; i < 3; i++)
		if (target[i] > 1e-6 || target[i] < -sim->setting[130 + i] - 1e-6)
			return true;
	return false;
}

static void replan(sim_t *sim)
{
	double next_entry = 0;
	for (int k = sim->count - 1; k >= 1; k--) {
		sim_block_t *b = nth_block(sim, k);
		b->entry = MIN(b->max_entry, sqrt(next_entry * next_entry + 2 * b->accel * b->length));
		next_entry = b->entry;
	}
}

static double junction_speed(const sim_t *sim, const double unit[3], double accel)
{
	double cos_theta = -(sim->prev_unit[0] * unit[0] + sim->prev_unit[1] * unit[1] + sim->prev_unit[2] * unit[2]);
	if (cos_theta > 0.999999)
		return 0;                  /* reversal */
	if (cos_theta < -0.999999)
		return INFINITY;           /* straight on */
	double sin_half = sqrt(0.5 * (1 - cos_theta));
	return sqrt(accel * sim->setting[11] * sin_half / (1 - sin_half));
}

void sim_plan_line(sim_t *sim, const double target[3], double feed, bool rapid)
{
	double delta[3], length = 0;
	bool steps = false;
	for (int i = 0; i < 3; i++) {
		double spm = sim->setting[100 + i];
		steps |= lround(target[i] * spm) != lround(sim->plan_pos[i] * spm);
		delta[i] = target[i] - sim->plan_pos[i];
		length += delta[i] * delta[i];
	}
	if (!steps)
		return;                    /* shorter than a step: GRBL plans nothing */
	length = sqrt(length);
	sim_block_t *b = nth_block(sim, sim->count);
	double nominal = rapid ? INFINITY : feed, accel = INFINITY;
	for (int i = 0; i < 3; i++) {
		b->unit[i] = delta[i] / length;
		double u = fabs(b->unit[i]);
		if (u < 1e-12)
			continue;
		nominal = MIN(nominal, sim->setting[110 + i] / u);
		accel = MIN(accel, sim->setting[120 + i] / u);
	}
	memcpy(b->start, sim->plan_pos, sizeof b->start);
	memcpy(b->target, target, sizeof b->target);
	b->length = length;
	b->nominal = nominal / 60;
	b->accel = accel;
	if (sim->count == 0 && sim->speed == 0)
		b->max_entry = 0;
	else
		b->max_entry = MIN(junction_speed(sim, b->unit, accel), MIN(b->nominal, sim->prev_nominal));
	b->entry = b->max_entry;
	memcpy(sim->plan_pos, target, sizeof sim->plan_pos);
	memcpy(sim->prev_unit, b->unit, sizeof sim->prev_unit);
	sim->prev_nominal = b->nominal;
	sim->count++;
	if (sim->empty_since >= 0) {
		sim->starved += sim->time - sim->empty_since;
		sim->empty_since = -1;
	}
	if (sim->state == SIM_IDLE)
		sim->state = SIM_RUN;
	replan(sim);
}

void sim_planner_flush(sim_t *sim)
{
	sim->head = sim->count = 0;
	sim->speed = sim->s = 0;
	memcpy(sim->plan_pos, sim->mpos, sizeof sim->plan_pos);
	memset(sim->prev_unit, 0, sizeof sim->prev_unit);
	sim->prev_nominal = 0;
	sim->empty_since = -1;
}

/* A plunge: the tool goes down into the material (work Z < 0); when it
 * starts to rise again the deepest point is one pit. */
static void track_plunge(sim_t *sim)
{
	double wco[3], w[3];
	sim_wco(sim, wco);
	for (int i = 0; i < 3; i++)
		w[i] = sim->mpos[i] - wco[i];
	if (w[2] < 0 && w[2] < sim->last_wz - 1e-9 && (!sim->plunging || w[2] < sim->bottom[2])) {
		sim->plunging = true;
		memcpy(sim->bottom, w, sizeof w);
		sim->bottom_time = sim->time;
	} else if (sim->plunging && w[2] > sim->bottom[2] + 1e-6) {
		sim->plunging = false;
		sim->pits++;
		if (sim->pit_log) {
			fprintf(sim->pit_log, "%.3f %.3f %.3f %.4f\n", sim->bottom[0], sim->bottom[1], sim->bottom[2],
				sim->bottom_time);
			fflush(sim->pit_log);
		}
	}
	sim->last_wz = w[2];
}

static void finish_homing(sim_t *sim)
{
	for (int i = 0; i < 3; i++)
		sim->mpos[i] = -sim->setting[27];
	sim_planner_flush(sim);
	sim_gcode_reset(sim);
	sim->state = SIM_IDLE;
	sim->alarm = 0;
	sim->answer_after_home = false;
	sim_answer(sim, 0);
}

/* One integration step of the current block; returns true when it ended. */
static bool step_block(sim_t *sim, double h)
{
	sim_block_t *b = nth_block(sim, 0);
	double rest = b->length - sim->s;
	double exit = sim->count > 1 ? nth_block(sim, 1)->entry : 0;
	double v = sim->speed, vn;
	if (sim->hold)
		vn = MAX(0.0, v - b->accel * h);
	else {
		vn = MIN(b->nominal, v + b->accel * h);
		vn = MIN(vn, sqrt(exit * exit + 2 * b->accel * MAX(0.0, rest - v * h)));
	}
	double ds = 0.5 * (v + vn) * h;
	if (ds >= rest) {
		memcpy(sim->mpos, b->target, sizeof sim->mpos);
		sim->head = (sim->head + 1) % SIM_PLANNER_BLOCKS;
		sim->count--;
		sim->s = 0;
		sim->speed = sim->count ? (sim->hold ? vn : MIN(vn, exit)) : 0;
		return true;
	}
	sim->s += ds;
	for (int i = 0; i < 3; i++)
		sim->mpos[i] = b->start[i] + b->unit[i] * sim->s;
	sim->speed = vn;
	return false;
}

static void finish_jog_cancel(sim_t *sim)
{
	sim_planner_flush(sim);
	sim->hold = sim->jog_cancel = false;
	sim->state = SIM_IDLE;
	memcpy(sim->gc.pos, sim->mpos, sizeof sim->gc.pos);
	sim->empty_since = sim->time;
}

static void check_probe_input(sim_t *sim)
{
	if (!sim->probing || sim->probe_touched || isnan(sim->probe_z) || sim->mpos[2] > sim->probe_z)
		return;
	sim->probe_touched = true;
	memcpy(sim->probe_pos, sim->mpos, sizeof sim->probe_pos);
	sim->probe_pos[2] = sim->probe_z;
	sim->hold = true;
}

void sim_advance(sim_t *sim, double dt)
{
	while (dt > 0) {
		if (sim->jog_cancel && sim->speed == 0) {
			finish_jog_cancel(sim);
			sim_process_input(sim);
			continue;
		}
		if (sim->probing && (sim->count == 0 || (sim->probe_touched && sim->speed == 0))) {
			sim_probe_finished(sim);
			sim_process_input(sim);
			continue;
		}
		if (sim->state == SIM_HOME) {
			double left = sim->home_until - sim->time;
			if (left > dt) {
				sim->time += dt;
				return;
			}
			sim->time += MAX(left, 0.0);
			dt -= MAX(left, 0.0);
			finish_homing(sim);
			sim_process_input(sim);
			continue;
		}
		if (sim->answer_after_dwell && sim->time >= sim->dwell_until) {
			sim->answer_after_dwell = false;
			sim->empty_since = sim->time;
			sim_answer(sim, 0);
			sim_process_input(sim);
		}
		bool stopped = sim->count == 0 || (sim->hold && sim->speed == 0);
		if (stopped && !sim->answer_after_dwell) {
			sim->time += dt;
			return;
		}
		double h = MIN(dt, STEP_SECONDS);
		dt -= h;
		sim->time += h;
		if (stopped)
			continue;
		bool ended = step_block(sim, h);
		track_plunge(sim);
		check_probe_input(sim);
		if (!ended)
			continue;
		if (sim->count == 0) {
			if (sim->state == SIM_RUN || sim->state == SIM_JOG)
				sim->state = SIM_IDLE;
			sim->empty_since = sim->time;
		}
		sim_process_input(sim);
	}
}
