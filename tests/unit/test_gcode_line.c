/*
 * test_gcode_line.c — the pure parts under the GRBL driver: line compaction
 * (real-time bytes stripped), EEPROM-writing lines, the modal tracker that
 * decides which lines certainly add a planner block, and the executed-lines
 * window (docs/design.md, "Progress").
 */
#include "drivers/gcode_line.h"
#include "drivers/grbl.h"
#include "drivers/grbl_progress.h"
#include "tests/harness.h"

TEST(compact_strips_spaces_comments_and_realtime_bytes)
{
	char out[64];
	EXPECT_INT_EQ(gcode_compact("g1 x1.5 (feed! hold?) y-2 ; tail ~", out, sizeof out), 9);
	EXPECT_STR_EQ(out, "G1X1.5Y-2");
	EXPECT_INT_EQ(gcode_compact("G0 X1!\x18\x85?~", out, sizeof out), 4);
	EXPECT_STR_EQ(out, "G0X1");
	EXPECT_INT_EQ(gcode_compact("G1 X123456789", out, 5), 12);  /* reports the full length when cut */
	EXPECT_STR_EQ(out, "G1X1");
}

TEST(words_follow_grbl_number_syntax)
{
	const char *p = "X-1.25Y.5Z";
	char letter;
	double v;
	EXPECT_INT_EQ(gcode_next_word(&p, &letter, &v), 1);
	EXPECT(letter == 'X' && v == -1.25);
	EXPECT_INT_EQ(gcode_next_word(&p, &letter, &v), 1);
	EXPECT(letter == 'Y' && v == 0.5);
	EXPECT_INT_EQ(gcode_next_word(&p, &letter, &v), -GRBL_ERR_BAD_NUMBER_FORMAT);
	p = "5X1";
	EXPECT_INT_EQ(gcode_next_word(&p, &letter, &v), -GRBL_ERR_EXPECTED_COMMAND_LETTER);
}

TEST(eeprom_writing_lines_are_recognised)
{
	static const char *const yes[] = { "$110=500", "$I=pit", "$N0=G21", "$RST=*", "G10L2P1X0", "G10P1L20X5", "G28.1", "G30.1" };
	static const char *const no[] = { "$$", "$I", "$H", "$X", "G10", "G28", "G30", "G1X10F100", "G2X1" };
	for (size_t i = 0; i < sizeof yes / sizeof *yes; i++)
		EXPECT_MSG(gcode_writes_eeprom(yes[i]), "%s writes EEPROM", yes[i]);
	for (size_t i = 0; i < sizeof no / sizeof *no; i++)
		EXPECT_MSG(!gcode_writes_eeprom(no[i]), "%s does not write EEPROM", no[i]);
}

TEST(tracker_counts_only_lines_that_certainly_plan_a_block)
{
	gcode_tracker_t t;
	const double zero[3] = { 0, 0, 0 }, spm[3] = { 250, 250, 250 };
	gcode_tracker_init(&t, zero, true, spm);
	EXPECT(gcode_tracker_adds_block(&t, "G0X10Y10"));
	EXPECT(!gcode_tracker_adds_block(&t, "G0X10Y10"));      /* zero length: GRBL plans nothing */
	EXPECT(!gcode_tracker_adds_block(&t, "G1X10.003F100"));  /* under one step (4 µm) */
	EXPECT(gcode_tracker_adds_block(&t, "Z-1"));             /* modal G1 */
	EXPECT(!gcode_tracker_adds_block(&t, "M3S1000"));
	EXPECT(!gcode_tracker_adds_block(&t, "G4P0.5"));
	EXPECT(gcode_tracker_adds_block(&t, "G91Z2"));
	EXPECT(!gcode_tracker_adds_block(&t, "Z0"));             /* incremental zero */
	EXPECT(gcode_tracker_adds_block(&t, "G90G20X1"));        /* 25.4 mm from 10 */
	EXPECT(!gcode_tracker_adds_block(&t, "G92X0"));
	EXPECT(!gcode_tracker_adds_block(&t, "G21X5"));          /* X unknown after G92 */
	EXPECT(gcode_tracker_adds_block(&t, "X6"));              /* known again from the absolute X5 */
	EXPECT(!gcode_tracker_adds_block(&t, "G80"));
	EXPECT(!gcode_tracker_adds_block(&t, "G53G0X0"));         /* machine coordinates: not followed */

	gcode_tracker_init(&t, zero, false, spm);                /* start position unknown */
	EXPECT(!gcode_tracker_adds_block(&t, "G0X1"));
	EXPECT(gcode_tracker_adds_block(&t, "G0X2"));
}

TEST(executed_window_lags_the_planner)
{
	block_ring_t r = { .count = 0 };
	/* lines 3, 5, 6, 9 added blocks; lines 0..10 acknowledged */
	block_ring_push(&r, 3);
	block_ring_push(&r, 5);
	block_ring_push(&r, 6);
	block_ring_push(&r, 9);
	EXPECT_INT_EQ(progress_executed(&r, 0, 11, 0), 11);  /* planner empty: all acknowledged lines done */
	EXPECT_INT_EQ(progress_executed(&r, 1, 11, 0), 9);   /* line 9 still moving */
	EXPECT_INT_EQ(progress_executed(&r, 2, 11, 0), 6);
	EXPECT_INT_EQ(progress_executed(&r, 4, 11, 0), 3);
	EXPECT_INT_EQ(progress_executed(&r, 5, 11, 2), 2);   /* more blocks than known lines: cannot tell */
	EXPECT_INT_EQ(progress_executed(&r, 3, 11, 7), 7);   /* never goes back */
}
