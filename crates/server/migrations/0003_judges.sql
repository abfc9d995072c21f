-- The judge number the server assigned to a participant whose id has no trailing digits,
-- under the methods that deal pairs out by judge number (NULL otherwise: the id's digits are
-- the number, or the method deals none). Unique, so two enrolments at once cannot take the
-- same number.
ALTER TABLE participants ADD COLUMN judge BIGINT;
CREATE UNIQUE INDEX participants_judge ON participants (judge);
