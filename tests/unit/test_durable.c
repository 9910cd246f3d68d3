/*
 * test_durable.c — the writer thread of daemon/durable.c on a real event
 * loop and real files: the last write of a path wins, a barrier completes
 * only after everything queued before it, a failed write says why, and
 * freeing the writer writes what is still queued.
 */
#include "tests/harness.h"
#include "daemon/durable.h"
#include "common/fileio.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct record {
	int calls, last_result, order[300];
	int n_order;
	bool barrier_done;
	int writes_before_barrier;
} record_t;

static record_t rec;

static void on_write(void *userdata, int result)
{
	rec.calls++;
	rec.last_result = result;
	if (rec.n_order < 300)
		rec.order[rec.n_order++] = (int)(intptr_t)userdata;
}

static void on_barrier(void *userdata, int result)
{
	rec.barrier_done = true;
	rec.writes_before_barrier = rec.calls;
	sd_event_exit(userdata, 0);
}

static char *read_text(const char *path)
{
	char *text = NULL;
	size_t len;
	return read_file_full(path, 1 << 20, &text, &len) == 0 ? text : NULL;
}

TEST(the_last_write_wins_and_a_barrier_follows_every_write_before_it)
{
	sd_event *e = NULL;
	ASSERT(sd_event_new(&e) >= 0);
	durable_t *w = NULL;
	ASSERT_OK(durable_new(e, &w));
	memset(&rec, 0, sizeof rec);
	char same[512], other[512];
	snprintf(same, sizeof same, "%s/state.json", harness_tmpdir());
	for (int i = 0; i < 200; i++) {
		char text[32];
		snprintf(text, sizeof text, "version %d", i);
		ASSERT_OK(durable_write_file(w, same, text, strlen(text), 0640, on_write, (void *)(intptr_t)i));
		snprintf(other, sizeof other, "%s/file%d", harness_tmpdir(), i % 10);
		ASSERT_OK(durable_write_file(w, other, text, strlen(text), 0600, NULL, NULL));
	}
	EXPECT(durable_pending(w));
	ASSERT_OK(durable_barrier(w, on_barrier, e));
	ASSERT(sd_event_loop(e) >= 0);
	EXPECT(rec.barrier_done);
	EXPECT_INT_EQ(rec.writes_before_barrier, 200);
	EXPECT_INT_EQ(rec.last_result, 0);
	bool in_order = rec.n_order == 200;
	for (int i = 0; i < rec.n_order; i++)
		in_order = in_order && rec.order[i] == i;
	EXPECT(in_order);
	char *text = read_text(same);
	EXPECT(text && !strcmp(text, "version 199"));
	free(text);
	snprintf(other, sizeof other, "%s/file3", harness_tmpdir());
	text = read_text(other);
	EXPECT(text && !strcmp(text, "version 193"));
	free(text);
	EXPECT(!durable_pending(w));
	durable_stats_t st;
	durable_get_stats(w, &st);
	EXPECT_INT_EQ(st.queued, 401);
	EXPECT_INT_EQ(st.files_written + st.superseded, 400);
	EXPECT_LE(st.batches, 401);
	durable_free(w);
	sd_event_unref(e);
}

TEST(a_failed_write_says_why_and_freeing_writes_what_is_queued)
{
	sd_event *e = NULL;
	ASSERT(sd_event_new(&e) >= 0);
	durable_t *w = NULL;
	ASSERT_OK(durable_new(e, &w));
	memset(&rec, 0, sizeof rec);
	char missing[512], late[512];
	snprintf(missing, sizeof missing, "%s/no/such/dir/state.json", harness_tmpdir());
	ASSERT_OK(durable_write_file(w, missing, "x", 1, 0640, on_write, NULL));
	durable_sync(w);
	EXPECT_INT_EQ(rec.calls, 1);
	EXPECT_INT_EQ(rec.last_result, -ENOENT);
	snprintf(late, sizeof late, "%s/late.json", harness_tmpdir());
	ASSERT_OK(durable_write_file(w, late, "late", 4, 0640, on_write, NULL));
	durable_free(w);
	EXPECT_INT_EQ(rec.calls, 2);
	char *text = read_text(late);
	EXPECT(text && !strcmp(text, "late"));
	free(text);
	sd_event_unref(e);
}
